"""Learning-curve figures from a run's metrics.jsonl (the one home for that picture)."""

from __future__ import annotations

from pathlib import Path

from gazebench.runtime.metrics_log import read_metrics

# The panels of a PPO run's learning_curve.png: metric key and its axis label.
PPO_CURVES = (
    ("train/success_rate", "success rate (last 100 train episodes)"),
    ("train/episode_reward", "episode return"),
    ("train/entropy", "policy entropy"),
)


def plot_learning_curve(
    metrics_path: str | Path,
    out_png: str | Path,
    panels: tuple[tuple[str, str], ...] = PPO_CURVES,
    title: str = "",
) -> Path | None:
    """One panel per metric against frames; None (and no file) when nothing was logged."""
    metrics_path = Path(metrics_path)
    if not metrics_path.exists():
        return None
    rows = read_metrics(metrics_path)
    series = []
    for key, label in panels:
        pts = [(r["step"], r[key]) for r in rows if r.get(key) is not None]
        if pts:
            series.append((label, pts))
    if not series:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(series), figsize=(4.2 * len(series), 3.4), squeeze=False)
    for ax, (label, pts) in zip(axes[0], series, strict=True):
        xs, ys = zip(*pts, strict=True)
        ax.plot(xs, ys, color="tab:blue")
        ax.set_xlabel("frames")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(out_png, dpi=100)
    plt.close(fig)
    return out_png
