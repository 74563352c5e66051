#!/usr/bin/env python3
"""The gaze-search seed's claims, tested on the finished runs of fusion_complexity-style ablate
dirs (any mix: other seeds, other fusions, the potential-shaped gaze reward).

Each run is one cell (complexity, fusion, gaze reward, shaping) and one seed; runs of a cell
are pooled over the dirs given (a cell and seed in two dirs is an error). Prints, as markdown:
the per-cell table (mean ± std over seeds, each seed, SPL, episode length, gaze-object IoU) and
the claims' contrasts, each with Welch's t-test on per-seed success, a 95% bootstrap CI of the
difference and the Holm-adjusted p over the contrasts listed (one family), the interaction
"(weighted + reward − baseline) in complex − in simple" as a Welch-Satterthwaite contrast of four
means, and the spread over seeds (weighted vs none) by the Brown-Forsythe test. Each contrast
also gives the seeds a cell at which its test would have 80% power were the observed
difference the true one (`stats.seeds_for_power`: a planning figure for an unresolved claim,
uncorrected). `--json` also writes them as JSON, `--png` plots success per cell.

    scripts/fusion_claims.py runs/ablate/A runs/ablate/B ... [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from gazebench.algos.stats import (  # noqa: E402
    contrast_test,
    difference_ci,
    holm,
    seeds_for_power,
    t_interval,
    welch_ttest,
)
from gazebench.tasks import ablate  # noqa: E402

METRICS = ("success_rate", "spl", "episode_length", "gaze_iou")
DENSE, POTENTIAL = "dense", "potential"
FUSIONS = ("none", "weighted", "channel", "bottleneck")


def _shaping(ablate_dir: Path) -> str:
    """The gaze reward's form every run of an ablate dir had: its base or overrides name it."""
    stored = OmegaConf.load(ablate_dir / ".hydra" / "config.yaml")
    given = [*map(str, stored.ablation.get("base") or []), *map(str, stored.get("overrides") or [])]
    return POTENTIAL if "reward.gaze_shaping=potential" in given else DENSE


def load_cells(dirs: list[Path]) -> dict[tuple, dict[int, dict[str, float]]]:
    """(complexity, fusion, gaze_scale, shaping) -> seed -> metrics, over every finished run."""
    cells: dict[tuple, dict[int, dict[str, float]]] = {}
    for d in dirs:
        shaping = _shaping(d)
        stored = OmegaConf.load(d / ".hydra" / "config.yaml")
        for name, study in ablate._studies(stored.ablation):
            for row in ablate.load_rows(d, name, study)[0]:
                scale = float(row["reward.gaze_scale"])
                key = (
                    str(row["env.complexity"]),
                    str(row["fusion"]),
                    scale,
                    shaping if scale > 0 else DENSE,  # no gaze reward: the two forms are one cell
                )
                seeds = cells.setdefault(key, {})
                if row["seed"] in seeds:
                    raise SystemExit(f"{d}: cell {key} seed {row['seed']} is also in another dir")
                seeds[row["seed"]] = {m: float(row[m]) for m in METRICS if m in row}
    return cells


def _values(cells, key, metric="success_rate") -> list[float]:
    runs = cells.get(key, {})
    return [runs[s].get(metric, float("nan")) for s in sorted(runs)]


def _label(key: tuple) -> str:
    complexity, fusion, scale, shaping = key
    reward = "0" if scale == 0 else f"{scale:g}" + (", potential" if shaping == POTENTIAL else "")
    return f"{fusion}/{reward}"


def contrasts(cells, reward: float) -> list[dict]:
    """The claims' contrasts where both cells ran with >= 2 seeds: each fusion without the gaze
    reward against none (per complexity); weighted fusion with the gaze reward (dense and
    potential-shaped) against none without; weighted against each other fusion in complex
    kitchens, with and without the reward."""
    out, seen = [], set()

    def add(claim: str, a: tuple, b: tuple) -> None:
        va, vb = _values(cells, a), _values(cells, b)
        if len(va) < 2 or len(vb) < 2 or (a, b) in seen:  # one test of a pair in the family
            return
        seen.add((a, b))
        diff, lo, hi = difference_ci(va, vb)
        t, p = welch_ttest(va, vb)
        power_n = seeds_for_power([va, vb], [1, -1])
        out.append(
            {
                "claim": claim,
                "complexity": a[0],
                "a": _label(a),
                "b": _label(b),
                "n": [len(va), len(vb)],
                "mean_a": float(np.mean(va)),
                "mean_b": float(np.mean(vb)),
                "diff": diff,
                "ci": [lo, hi],
                "t": t,
                "p": p,
                "seeds_for_80pct_power": power_n,
            }
        )

    for c in ("simple", "complex"):
        base = (c, "none", 0.0, DENSE)
        for fusion in ("weighted", "channel", "bottleneck"):
            add("features alone ≈ baseline", (c, fusion, 0.0, DENSE), base)
        for shaping in (DENSE, POTENTIAL):
            add("features + gaze reward > baseline", (c, "weighted", reward, shaping), base)
    for scale in (0.0, reward):
        for other in ("none", "channel", "bottleneck"):
            add(
                "weighted best in complex kitchens",
                ("complex", "weighted", scale, DENSE),
                ("complex", other, scale, DENSE),
            )
    # the advantage grows with complexity: (a - b in complex) - (a - b in simple)
    for shaping in (DENSE, POTENTIAL):
        keys = [
            ("complex", "weighted", reward, shaping),
            ("complex", "none", 0.0, DENSE),
            ("simple", "weighted", reward, shaping),
            ("simple", "none", 0.0, DENSE),
        ]
        groups = [_values(cells, k) for k in keys]
        if all(len(g) >= 2 for g in groups):
            value, lo, hi, t, p = contrast_test(groups, [1, -1, -1, 1])
            power_n = seeds_for_power(groups, [1, -1, -1, 1])
            out.append(
                {
                    "claim": "the advantage grows with complexity",
                    "complexity": "complex − simple",
                    "a": _label(keys[0]),
                    "b": _label(keys[1]),
                    "n": [len(g) for g in groups],
                    "mean_a": float(np.mean(groups[0]) - np.mean(groups[1])),
                    "mean_b": float(np.mean(groups[2]) - np.mean(groups[3])),
                    "diff": value,
                    "ci": [lo, hi],
                    "t": t,
                    "p": p,
                    "seeds_for_80pct_power": power_n,
                }
            )
    ps = holm([o["p"] for o in out])
    for o, p in zip(out, ps, strict=True):
        o["p_holm"] = p
    return out


def variance_tests(cells, reward: float) -> list[dict]:
    """Lower variance with gaze: the spread over seeds of weighted fusion against none, at the
    same reward, by the Brown-Forsythe test (Levene's, median-centred), per complexity."""
    from scipy import stats

    out = []
    for c in ("simple", "complex"):
        for scale in (0.0, reward):
            a, b = (
                _values(cells, (c, "weighted", scale, DENSE)),
                _values(cells, (c, "none", scale, DENSE)),
            )
            if len(a) < 2 or len(b) < 2:
                continue
            p = float(stats.levene(a, b, center="median").pvalue)
            out.append(
                {
                    "complexity": c,
                    "a": _label((c, "weighted", scale, DENSE)),
                    "b": _label((c, "none", scale, DENSE)),
                    "n": [len(a), len(b)],
                    "std_a": float(np.std(a, ddof=1)),
                    "std_b": float(np.std(b, ddof=1)),
                    "p": p,
                }
            )
    return out


def _f(x: float, digits: int = 3) -> str:
    return "nan" if x != x else f"{x:.{digits}f}"


def _cell_order(key: tuple) -> tuple:
    """Cells by kitchen, then none, weighted, channel, bottleneck, then reward and shaping."""
    return (key[0] != "simple", FUSIONS.index(key[1]) if key[1] in FUSIONS else 9, key[2], key[3])


def table(cells) -> str:
    header = ["complexity", "fusion / gaze reward", "success mean ± std", "seeds", "per seed"]
    header += ["SPL", "episode length", "gaze-object IoU"]
    rows = []
    for key in sorted(cells, key=_cell_order):
        v = _values(cells, key)
        std = float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")
        extra = [
            _f(float(np.mean(_values(cells, key, m))), 3 if m != "episode_length" else 1)
            for m in METRICS[1:]
        ]
        seeds = ", ".join(f"{x:.2f}" for x in v)
        rows.append(
            [
                key[0],
                _label(key),
                f"{_f(float(np.mean(v)))} ± {_f(std)}",
                str(len(v)),
                seeds,
                *extra,
            ]
        )
    return _md(header, rows)


def _md(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows])


def _seeds(n: float) -> str:
    """`stats.seeds_for_power`'s figure: seeds a cell at which the test would have 80% power
    (uncorrected), were the observed difference and spreads the true ones."""
    return str(int(n)) if np.isfinite(n) else "> 1000"


def tests_table(tests: list[dict]) -> str:
    header = [
        "claim",
        "complexity",
        "a − b",
        "n",
        "difference [95% CI]",
        "Welch p",
        "Holm p",
        "seeds a cell for 80% power",
    ]
    return _md(
        header,
        [
            [
                o["claim"],
                o["complexity"],
                f"{o['a']} − {o['b']}",
                ", ".join(map(str, o["n"])),
                f"{o['diff']:+.3f} [{o['ci'][0]:+.3f}, {o['ci'][1]:+.3f}]",
                _f(o["p"]),
                _f(o["p_holm"]),
                _seeds(o["seeds_for_80pct_power"]),
            ]
            for o in tests
        ],
    )


def _baseline(baselines: dict, complexity: str, policy: str, seeds: set[int]) -> float:
    """The mean success of `policy` (random, greedy_oracle) on the episode sets of `seeds`."""
    runs = baselines.get("runs", {})
    vals = [
        runs[f"{complexity}_{policy}_s{s}"]["success_rate"]
        for s in sorted(seeds)
        if f"{complexity}_{policy}_s{s}" in runs
    ]
    return float(np.mean(vals)) if vals else float("nan")


def plot(cells, path: Path, baselines: dict | None = None) -> None:
    """Success per cell: the mean over seeds with its 95% t interval, each seed a dot, and the
    random policy's mean over the same seeds' episode sets (dashed) where `baselines` has it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [c for c in ("simple", "complex") if any(k[0] == c for k in cells)]
    fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 3.8), squeeze=False)
    for ax, c in zip(axes[0], groups, strict=True):
        keys = sorted((k for k in cells if k[0] == c), key=_cell_order)
        for i, key in enumerate(keys):
            v = _values(cells, key)
            m, lo, hi = t_interval(v)
            colour = (
                "tab:green" if key[3] == POTENTIAL else ("tab:orange" if key[2] > 0 else "tab:blue")
            )
            ax.bar(i, m, color=colour, alpha=0.6)
            if lo == lo:
                ax.errorbar(i, m, yerr=[[m - lo], [hi - m]], color="black", capsize=3)
            ax.plot([i] * len(v), v, "k.", alpha=0.6)
        if baselines:
            seeds = {s for k in keys for s in cells[k]}
            r = _baseline(baselines, c, "random", seeds)
            if r == r:
                ax.axhline(r, ls="--", color="grey", label=f"random {r:.2f}")
                ax.legend(loc="upper right", fontsize=8)
        ax.set_xticks(
            range(len(keys)),
            [_label(k).replace(", potential", "\npotential") for k in keys],
            rotation=45,
            ha="right",
            fontsize=8,
        )
        ax.set_ylim(0, 1)
        ax.set_title(f"{c} kitchens: held-out success (mean, 95% t interval, seeds)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def variance_table(tests: list[dict]) -> str:
    header = [
        "lower variance with gaze",
        "complexity",
        "std over seeds (a, b)",
        "n",
        "Brown-Forsythe p",
    ]
    return _md(
        header,
        [
            [
                f"{o['a']} vs {o['b']}",
                o["complexity"],
                f"{o['std_a']:.3f}, {o['std_b']:.3f}",
                ", ".join(map(str, o["n"])),
                _f(o["p"]),
            ]
            for o in tests
        ],
    )


def _strict(value):
    """The value with every non-finite float as None, for strict JSON."""
    if isinstance(value, dict):
        return {k: _strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_strict(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dirs", nargs="+", type=Path, help="ablate dirs (fusion_complexity grids)")
    ap.add_argument("--reward", type=float, default=0.05, help="the gaze reward's 'on' value")
    ap.add_argument("--json", type=Path, help="also write cells and tests here")
    ap.add_argument("--png", type=Path, help="also plot success per cell here")
    ap.add_argument("--baselines", type=Path, help="random/oracle evals (baselines.json) to plot")
    args = ap.parse_args(argv)
    for d in args.dirs:
        if not ablate.is_ablate_dir(d):
            raise SystemExit(f"{d}: not an ablate dir")
    cells = load_cells(args.dirs)
    tests = contrasts(cells, args.reward)
    print(table(cells))
    print()
    print(tests_table(tests))
    spread = variance_tests(cells, args.reward)
    print()
    print(variance_table(spread))
    if args.json:
        data = {
            "dirs": [str(d) for d in args.dirs],
            "cells": {
                " ".join(map(str, k)): {str(s): m for s, m in v.items()} for k, v in cells.items()
            },
            "tests": tests,
            "variance_tests": spread,
        }
        args.json.write_text(json.dumps(_strict(data), indent=1, allow_nan=False))
    if args.png:
        baselines = json.loads(args.baselines.read_text()) if args.baselines else None
        plot(cells, args.png, baselines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
