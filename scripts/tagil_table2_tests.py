"""Table 2's numbers from tagil ablate dirs: per policy, over the seeds every policy finished,
accuracy, hard-state accuracy and game score (mean ± std), epochs, and Welch's t-tests of each
pair (docs/results/tagil/README.md, table2_breakout_paper_budget/welch_*seeds.txt).

    python scripts/tagil_table2_tests.py <ablate run dir> [<ablate run dir> ...] \
        [--runs-csv <a report's runs.csv> ...]

`--runs-csv` adds the runs of an ablation whose run dirs are gone, from the `runs.csv` its
`gazebench report` wrote (columns seed, imitation, accuracy, score): those runs carry accuracy
and score only, so each metric is tabled over the runs that have it, with its count. A
(policy, seed) given twice is an error, not counted twice.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

from gazebench.algos.stats import welch_ttest

POLICIES = ("bc", "agil", "tagil")
METRICS = {"acc": "eval/accuracy", "hard": "eval/accuracy_hard", "score": "eval/score_mean"}
CSV_COLUMNS = {"acc": "accuracy", "score": "score"}


def _dir_rows(ablate_dir: Path) -> list[dict]:
    rows = []
    for summary_file in sorted(ablate_dir.glob("*/summary.json")):
        job = json.loads((summary_file.parent / "ablate_job.json").read_text())
        if job["study"] != "main":
            continue
        s = json.loads(summary_file.read_text())
        row = {k: s["metrics"].get(key) for k, key in METRICS.items()}
        rows.append({"seed": job["seed"], "policy": s["policy"], "epochs": s["epochs"], **row})
    return rows


def _csv_rows(runs_csv: Path) -> list[dict]:
    with runs_csv.open(newline="") as f:
        return [
            {
                "seed": int(r["seed"]),
                "policy": r["imitation"],
                "epochs": None,
                "hard": None,
                **{k: float(r[col]) for k, col in CSV_COLUMNS.items()},
            }
            for r in csv.DictReader(f)
        ]


def table2_rows(
    ablate_dirs: str | Path | list, runs_csvs: tuple | list = ()
) -> dict[str, list[dict]]:
    """The main study's finished runs by policy, restricted to the seeds all policies have."""
    if isinstance(ablate_dirs, (str, Path)):
        ablate_dirs = [ablate_dirs]
    rows = [r for d in ablate_dirs for r in _dir_rows(Path(d))]
    rows += [r for c in runs_csvs for r in _csv_rows(Path(c))]
    seen = set()
    for r in rows:
        key = (r["policy"], r["seed"])
        if key in seen:
            raise SystemExit(f"policy {r['policy']} seed {r['seed']} is given twice")
        seen.add(key)
    seeds = [{r["seed"] for r in rows if r["policy"] == p} for p in POLICIES]
    common = set.intersection(*seeds)
    return {p: [r for r in rows if r["policy"] == p and r["seed"] in common] for p in POLICIES}


def _values(rs: list[dict], k: str) -> list[float]:
    return [r[k] for r in rs if r[k] is not None]


def _mean_std(v: list[float], n_runs: int) -> str:
    if len(v) < 2:
        return f"n = {len(v)}"
    n = "" if len(v) == n_runs else f" (n = {len(v)})"
    return f"{statistics.mean(v):.3f} ± {statistics.stdev(v):.3f}{n}"


def report(by_policy: dict[str, list[dict]]) -> list[str]:
    """One line per policy, then Welch's t-test of each pair on each metric that has 2+ runs."""
    lines = [f"complete seeds {sorted(r['seed'] for r in by_policy['bc'])}"]
    for p, rs in by_policy.items():
        parts = [p] + [f"{k} {_mean_std(_values(rs, k), len(rs))}" for k in METRICS]
        epochs = _values(rs, "epochs")
        if epochs:
            n = "" if len(epochs) == len(rs) else f" (n = {len(epochs)})"
            parts.append(f"epochs {min(epochs)}-{max(epochs)}{n}")
        lines.append(", ".join(parts))
    for a, b in (("tagil", "agil"), ("agil", "bc"), ("tagil", "bc")):
        for k in METRICS:
            va, vb = _values(by_policy[a], k), _values(by_policy[b], k)
            if min(len(va), len(vb)) < 2:
                continue
            t, pv = welch_ttest(va, vb)
            lines.append(f"{a} vs {b} {k}: t = {t:.3f}, p = {pv:.2g} (n = {len(va)}, {len(vb)})")
    return lines


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ablate_dirs", nargs="*", type=Path)
    ap.add_argument("--runs-csv", action="append", default=[], type=Path)
    args = ap.parse_args(argv)
    if not args.ablate_dirs and not args.runs_csv:
        ap.error("give an ablate run dir or --runs-csv")
    print("\n".join(report(table2_rows(args.ablate_dirs, args.runs_csv))))


if __name__ == "__main__":
    main()
