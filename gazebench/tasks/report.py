"""`gazebench report DIR`: a table of every finished run under DIR, and their learning curves."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.metrics_log import read_metrics
from gazebench.runtime.validate import value_or_none


def _dir(cfg: DictConfig) -> Path:
    value = value_or_none(cfg, "dir")
    if not value:
        raise ConfigError("dir is required: gazebench report <runs dir | sweep dir>")
    path = Path(str(value)).expanduser()
    if not path.is_dir():
        raise ConfigError(f"dir={value}: no such directory")
    return path


def finished_runs(root: Path, exclude: Path | None = None) -> list[Path]:
    """Run dirs under `root` that wrote summary.json (a failed or running one has none)."""
    runs = sorted(p.parent for p in root.rglob("summary.json"))
    return [
        r
        for r in runs
        if exclude is None or exclude.resolve() not in (r.resolve(), *r.resolve().parents)
    ]


def validate(cfg: DictConfig) -> None:
    root = _dir(cfg)
    if not finished_runs(root):
        raise ConfigError(f"dir={root}: holds no finished run (no summary.json below it)")


def run(cfg: DictConfig) -> dict[str, Any]:
    root = _dir(cfg)
    out = Path(cfg.paths.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = finished_runs(root, exclude=out)
    columns = list(cfg.columns)
    rows = []
    for r in runs:
        summary = json.loads((r / "summary.json").read_text())
        overrides_file = r / ".hydra" / "overrides.yaml"
        overrides = list(OmegaConf.load(overrides_file)) if overrides_file.exists() else []
        metrics = summary.get("metrics") or {}
        rows.append(
            {
                "run": str(r.relative_to(root)) if r != root else ".",
                "command": summary.get("command"),
                "seed": summary.get("seed"),
                "overrides": " ".join(str(o) for o in overrides),
                **{
                    c: metrics.get(c, math.nan)
                    if isinstance(metrics.get(c, math.nan), int | float)
                    else math.nan
                    for c in columns
                },
            }
        )
    shown = [
        c for c in columns if any(isinstance(r[c], float) and math.isfinite(r[c]) for r in rows)
    ]
    with (out / "report.csv").open("w", newline="") as f:
        w = csv.DictWriter(
            f, fieldnames=["run", "command", "seed", "overrides", *shown], extrasaction="ignore"
        )
        w.writeheader()
        w.writerows(rows)
    header = ["run", "command", "seed", "overrides", *shown]
    lines = [
        f"# report of {root}",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for r in rows:
        lines.append("| " + " | ".join(_cell(r[h]) for h in header) + " |")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    _print(rows, header, title=f"{len(rows)} finished runs under {root}")
    curves = _plot_curves(out / "report.png", root, runs, str(cfg.curve))
    write_summary(cfg, {"runs": len(rows), "curves": curves}, dir=str(root))
    return {"runs": len(rows), "curves": curves}


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.3f}"
    return "" if v is None else str(v)


def _print(rows: list[dict], header: list[str], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for h in header:
        table.add_column(h, overflow="fold")
    for r in rows:
        table.add_row(*(_cell(r[h]) for h in header))
    Console(width=max(120, 18 * len(header))).print(table)


def _plot_curves(path: Path, root: Path, runs: list[Path], key: str) -> int:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    n = 0
    for r in runs:
        if not (r / "metrics.jsonl").exists():
            continue
        points = [
            (m["step"], m[key]) for m in read_metrics(r / "metrics.jsonl") if m.get(key) is not None
        ]
        if points:
            xs, ys = zip(*points, strict=True)
            ax.plot(xs, ys, label=str(r.relative_to(root)) if r != root else ".")
            n += 1
    ax.set_xlabel("step (frames or epochs)")
    ax.set_ylabel(key)
    if n and n <= 12:
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return n
