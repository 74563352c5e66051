"""Table 2's numbers from a tagil ablate dir: per policy, over the seeds every policy finished,
accuracy, hard-state accuracy and game score (mean ± std), epochs, and Welch's t-tests of each
pair (docs/results/tagil/README.md, table2_breakout_paper_budget/welch_8seeds.txt).

    python scripts/tagil_table2_tests.py <ablate run dir>
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path

from gazebench.algos.stats import welch_ttest

POLICIES = ("bc", "agil", "tagil")
METRICS = {"acc": "eval/accuracy", "hard": "eval/accuracy_hard", "score": "eval/score_mean"}


def table2_rows(ablate_dir: str | Path) -> dict[str, list[dict]]:
    """The main study's finished runs by policy, restricted to the seeds all policies have."""
    rows = []
    for summary_file in Path(ablate_dir).glob("*/summary.json"):
        job = json.loads((summary_file.parent / "ablate_job.json").read_text())
        if job["study"] != "main":
            continue
        s = json.loads(summary_file.read_text())
        row = {k: s["metrics"].get(key) for k, key in METRICS.items()}
        rows.append({"seed": job["seed"], "policy": s["policy"], "epochs": s["epochs"], **row})
    seeds = [{r["seed"] for r in rows if r["policy"] == p} for p in POLICIES]
    common = set.intersection(*seeds)
    return {p: [r for r in rows if r["policy"] == p and r["seed"] in common] for p in POLICIES}


def report(by_policy: dict[str, list[dict]]) -> list[str]:
    lines = [f"complete seeds {sorted(r['seed'] for r in by_policy['bc'])}"]
    for p, rs in by_policy.items():
        parts = [p]
        for k in METRICS:
            v = [r[k] for r in rs]
            parts.append(f"{k} {statistics.mean(v):.3f} ± {statistics.stdev(v):.3f}")
        parts.append(f"epochs {min(r['epochs'] for r in rs)}-{max(r['epochs'] for r in rs)}")
        lines.append(", ".join(parts))
    for a, b in (("tagil", "agil"), ("agil", "bc"), ("tagil", "bc")):
        for k in METRICS:
            t, pv = welch_ttest([r[k] for r in by_policy[a]], [r[k] for r in by_policy[b]])
            lines.append(f"{a} vs {b} {k}: t = {t:.3f}, p = {pv:.2g}")
    return lines


if __name__ == "__main__":
    print("\n".join(report(table2_rows(sys.argv[1]))))
