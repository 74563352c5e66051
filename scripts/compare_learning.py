#!/usr/bin/env python3
"""Two or more learning curves of `scripts/learning_results.py`, compared with statistics.

Each input is a results.json of that script (a config's seeds, every checkpoint scored on the
same held-out episodes) with a label: `--run linear=path/results.json --run constant=...`.
They must share frames, episodes and eval seed (the overrides are what is compared). It
writes `compare.json`, `compare.md` (per checkpoint: each config's mean and 95% t-interval
over seeds) and `compare.png` (means with bands, random and oracle), and prints the summary:
for each config against the first, at the last checkpoint and averaged over every
checkpoint (a steadier score than one point), the difference of means with its bootstrap
95% CI and Welch's p, and where the same seeds ran in both, the paired t-test's p.

    scripts/compare_learning.py --run constant=a/results.json --run linear=b/results.json \
        --out docs/results/learning/lr_schedule
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_SAME = ("frames", "episodes", "eval_seed")


class InputError(Exception):
    """A bad --run: one line naming the file and what is wrong."""


def load_runs(specs: list[str]) -> dict[str, dict]:
    """label -> results.json contents, checked to be comparable."""
    runs: dict[str, dict] = {}
    for spec in specs:
        label, sep, path = spec.partition("=")
        if not sep or not label or not path:
            raise InputError(f"--run {spec!r}: expected LABEL=PATH/results.json")
        if label in runs:
            raise InputError(f"--run {spec!r}: label {label!r} given twice")
        p = Path(path)
        try:
            data = json.loads(p.read_text())
        except FileNotFoundError:
            raise InputError(f"{p}: no such file") from None
        except json.JSONDecodeError as e:
            raise InputError(f"{p}: not JSON ({e.msg}, line {e.lineno})") from None
        missing = [k for k in ("seeds", "curve", "final", *_SAME[:2]) if k not in data]
        if missing:
            raise InputError(f"{p}: not a learning_results.py results.json (no {missing[0]!r})")
        data.setdefault("eval_seed", 0)
        runs[label] = data
    if len(runs) < 2:
        raise InputError("--run: give at least two results to compare")
    first_label, first = next(iter(runs.items()))
    for label, data in runs.items():
        for key in _SAME:
            if data[key] != first[key]:
                raise InputError(
                    f"--run {label}: {key}={data[key]} but {first_label} has {first[key]}; "
                    f"only runs on the same work compare"
                )
    return runs


def common_frames(runs: dict[str, dict]) -> list[int]:
    """Checkpoint frames every run scored for all its seeds, ascending."""
    sets = [
        {int(f) for f, by_seed in d["curve"].items() if len(by_seed) == len(d["seeds"])}
        for d in runs.values()
    ]
    return sorted(set.intersection(*sets))


def per_seed(data: dict, frames: list[int]) -> dict[int, list[float]]:
    """seed -> its success at each of `frames`."""
    return {int(s): [float(data["curve"][str(f)][str(s)]) for f in frames] for s in data["seeds"]}


def compare(runs: dict[str, dict]) -> dict:
    import numpy as np
    from scipy import stats as st

    from gazebench.algos.stats import difference_ci, t_interval, welch_ttest

    frames = common_frames(runs)
    if not frames:
        raise InputError("--run: the results share no checkpoint frames")
    seeds = {label: per_seed(d, frames) for label, d in runs.items()}

    table = {
        label: [t_interval([s[i] for s in by_seed.values()]) for i in range(len(frames))]
        for label, by_seed in seeds.items()
    }

    def score_of(curve: list[float], score: str) -> float:
        return curve[-1] if score == "last" else float(np.mean(curve))

    scores = ("last", "mean_over_checkpoints")
    summaries = {
        label: {sc: [score_of(c, sc) for c in by_seed.values()] for sc in scores}
        for label, by_seed in seeds.items()
    }
    base = next(iter(runs))
    contrasts = {}
    for label in list(runs)[1:]:
        out = {}
        shared = sorted(set(seeds[label]) & set(seeds[base]))
        for score in scores:
            a, b = summaries[label][score], summaries[base][score]
            diff, lo, hi = difference_ci(a, b)
            p = welch_ttest(a, b)[1] if len(a) > 1 and len(b) > 1 else math.nan
            x = [score_of(seeds[label][s], score) for s in shared]
            y = [score_of(seeds[base][s], score) for s in shared]
            paired = math.nan
            if len(shared) > 1 and np.ptp(np.subtract(x, y)) > 0:
                paired = float(st.ttest_rel(x, y).pvalue)
            out[score] = {
                "difference": diff,
                "ci95": [lo, hi],
                "welch_p": p,
                "paired_p": paired,
                "paired_seeds": shared,
            }
        contrasts[f"{label} - {base}"] = out

    def baseline(label: str, key: str) -> float:
        fin = runs[label]["final"].values()
        return float(np.mean([m[key] for m in fin if key in m])) if fin else math.nan

    return {
        "frames": frames,
        "runs": {
            label: {
                "seeds": sorted(seeds[label]),
                "overrides": runs[label].get("overrides", []),
                "commit": runs[label].get("commit"),
                "train_commits": runs[label].get("train_commits"),
                "machine": runs[label].get("machine"),
                "per_seed": {str(s): v for s, v in seeds[label].items()},
                "mean_ci": table[label],
                "random": baseline(label, "eval_random/success_rate"),
                "oracle": baseline(label, "eval_oracle/success_rate"),
                **summaries[label],
            }
            for label in runs
        },
        "contrasts": contrasts,
        "episodes": runs[base]["episodes"],
    }


def _fmt(m: float, lo: float, hi: float) -> str:
    return f"{m:.3f}" if math.isnan(lo) else f"{m:.3f} [{lo:.2f}, {hi:.2f}]"


def markdown(result: dict) -> str:
    labels = list(result["runs"])
    lines = [
        "| frames | " + " | ".join(labels) + " |",
        "|---|" + "---|" * len(labels),
    ]
    for i, f in enumerate(result["frames"]):
        cells = [_fmt(*result["runs"][lab]["mean_ci"][i]) for lab in labels]
        lines.append(f"| {f:,} | " + " | ".join(cells) + " |")
    lines += ["", "| contrast | score | difference [95% CI] | Welch p | paired p (seeds) |"]
    lines.append("|---|---|---|---|---|")
    for name, scores in result["contrasts"].items():
        for score, c in scores.items():
            lo, hi = c["ci95"]
            lines.append(
                f"| {name} | {score.replace('_', ' ')} | {c['difference']:+.3f} "
                f"[{lo:+.2f}, {hi:+.2f}] | {fmt_p(c['welch_p'])} | "
                f"{fmt_p(c['paired_p'])} ({len(c['paired_seeds'])}) |"
            )
    return "\n".join(lines) + "\n"


def fmt_p(p: float) -> str:
    """A p-value to 3 decimals, or in scientific notation below 0.001 (never "0.000")."""
    return f"{p:.3f}" if math.isnan(p) or p >= 0.001 else f"{p:.1e}"


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    xs = result["frames"]
    for (label, r), color in zip(result["runs"].items(), plt.cm.tab10.colors, strict=False):
        m = [c[0] for c in r["mean_ci"]]
        ax.plot(xs, m, color=color, lw=2, label=f"{label} ({len(r['seeds'])} seeds)")
        if len(r["seeds"]) > 1:
            ax.fill_between(
                xs,
                [c[1] for c in r["mean_ci"]],
                [c[2] for c in r["mean_ci"]],
                color=color,
                alpha=0.15,
            )
    first = next(iter(result["runs"].values()))
    ax.axhline(first["random"], color="tab:red", ls="--", lw=1, label="uniform random")
    ax.axhline(first["oracle"], color="tab:green", ls="--", lw=1, label="greedy oracle")
    ax.set_xlabel("training frames")
    ax.set_ylabel(f"success rate, {result['episodes']} held-out test episodes")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--run", action="append", required=True, metavar="LABEL=RESULTS_JSON")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    try:
        result = compare(load_runs(args.run))
    except InputError as e:
        print(f"compare_learning: {e}", file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "compare.json").write_text(json.dumps(result, indent=2))
    (args.out / "compare.md").write_text(markdown(result))
    plot(result, args.out / "compare.png")
    print(markdown(result), end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
