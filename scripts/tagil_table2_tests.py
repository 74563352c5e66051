"""Table 2's numbers from tagil ablate dirs: per policy, over the seeds every policy finished,
accuracy, hard-state accuracy and game score (mean ± std), epochs, and Welch's t-tests of each
pair (docs/results/tagil/README.md, table2_breakout_paper_budget/welch_*seeds.txt).

    python scripts/tagil_table2_tests.py <ablate run dir> [<ablate run dir> ...] \
        [--runs-csv <a report's runs.csv> ...]

`--runs-csv` adds the runs of an ablation whose run dirs are gone, from the `runs.csv` its
`gazebench report` wrote (columns seed, imitation, accuracy, score): those runs carry accuracy
and score only, so each metric is tabled over the runs that have it, with its count. A
(policy, seed) given twice is an error, not counted twice.

`--hard-from <an earlier output of this script> --hard-states N` fills in the hard-state
accuracy of those runs from that output's per-policy mean ± std (3 decimals) over the same
seeds. It is exact, not an approximation: each run's hard-state accuracy is k/N (k of the
validation set's N hard states), so the rounded mean and std give back the integer sum of the k
and of their squares, and the pooled mean, std and Welch test need nothing else. A mean ± std
that no integer sums, or several, reproduce is an error (a std of about 0.1 or more over 8 runs
of k/26 can be ambiguous at 3 decimals; Breakout's are 0.027-0.056 and are not).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import statistics
from pathlib import Path

from scipy import stats

from gazebench.algos.stats import welch_ttest

POLICIES = ("bc", "agil", "tagil")
PAIRS = (("tagil", "agil"), ("agil", "bc"), ("tagil", "bc"))  # each Welch test's (a, b)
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


class Moments:
    """Sums of k and k^2 over n runs whose values are k / grain (integer k)."""

    def __init__(self, n: int, s: int, q: int, grain: int) -> None:
        self.n, self.s, self.q, self.grain = n, s, q, grain

    @classmethod
    def from_rounded(cls, n: int, mean: float, std: float, grain: int) -> Moments:
        """The one (sum k, sum k^2) whose mean and std round to these; several or none: error."""
        s0 = round(mean * n * grain)
        q0 = round(std**2 * grain**2 * (n - 1) + s0**2 / n)
        found = [
            m
            for s in range(s0 - 2, s0 + 3)
            for q in range(q0 - 3 * n, q0 + 3 * n + 1)
            if q * n >= s * s
            and f"{(m := cls(n, s, q, grain)).mean:.3f}" == f"{mean:.3f}"
            and f"{m.std:.3f}" == f"{std:.3f}"
        ]
        if len(found) != 1:
            what = "no set" if not found else f"{len(found)} sets (ambiguous)"
            raise SystemExit(f"{mean:.3f} ± {std:.3f} over {n} runs is {what} of k/{grain}")
        return found[0]

    def add(self, values: list[float]) -> Moments:
        k = [round(v * self.grain) for v in values]
        if any(abs(v * self.grain - kv) > 1e-6 for v, kv in zip(values, k, strict=True)):
            raise SystemExit(f"hard-state accuracies {values} are not multiples of 1/{self.grain}")
        return Moments(self.n + len(k), self.s + sum(k), self.q + sum(x * x for x in k), self.grain)

    @property
    def mean(self) -> float:
        return self.s / self.n / self.grain

    @property
    def var(self) -> float:
        return (self.q - self.s**2 / self.n) / (self.n - 1) / self.grain**2

    @property
    def std(self) -> float:
        return math.sqrt(max(self.var, 0.0))


_LINE = re.compile(r"^(\w+), acc .*?, hard ([0-9.]+) ± ([0-9.]+)")


def read_hard(path: Path, grain: int) -> tuple[list[int], dict[str, Moments]]:
    """An earlier output's complete seeds and each policy's hard-state moments."""
    lines = path.read_text().splitlines()
    seeds = json.loads(lines[0].removeprefix("complete seeds "))
    out = {}
    for line in lines[1:]:
        m = _LINE.match(line)
        if m and m.group(1) in POLICIES:
            out[m.group(1)] = Moments.from_rounded(
                len(seeds), float(m.group(2)), float(m.group(3)), grain
            )
    if set(out) != set(POLICIES):
        raise SystemExit(f"{path}: no hard-state line for {sorted(set(POLICIES) - set(out))}")
    return seeds, out


def pooled_hard(
    by_policy: dict[str, list[dict]], seeds: list[int], prior: dict[str, Moments]
) -> dict[str, Moments]:
    """Each policy's hard-state moments: `prior` for `seeds` (runs without the metric), the
    runs' own values for the rest."""
    out = {}
    for p, rs in by_policy.items():
        missing = sorted(r["seed"] for r in rs if r["hard"] is None)
        if missing != sorted(seeds):
            raise SystemExit(
                f"{p}: the runs without hard-state accuracy are seeds {missing}, "
                f"the --hard-from file's are {sorted(seeds)}"
            )
        out[p] = prior[p].add(_values(rs, "hard"))
    return out


def report_hard(pooled: dict[str, Moments]) -> list[str]:
    lines = [f"{p}, hard {m.mean:.3f} ± {m.std:.3f} (n = {m.n})" for p, m in pooled.items()]
    for a, b in PAIRS:
        x, y = pooled[a], pooled[b]
        t, pv = stats.ttest_ind_from_stats(x.mean, x.std, x.n, y.mean, y.std, y.n, equal_var=False)
        lines.append(f"{a} vs {b} hard: t = {t:.3f}, p = {pv:.2g} (n = {x.n}, {y.n})")
    return lines


def _count(n: int, n_runs: int) -> str:
    """ " (n = 2)" where a metric covers fewer than all the policy's runs."""
    return "" if n == n_runs else f" (n = {n})"


def _mean_std(v: list[float], n_runs: int) -> str:
    if len(v) < 2:
        return f"n = {len(v)}"
    return f"{statistics.mean(v):.3f} ± {statistics.stdev(v):.3f}{_count(len(v), n_runs)}"


def report(by_policy: dict[str, list[dict]]) -> list[str]:
    """One line per policy, then Welch's t-test of each pair on each metric that has 2+ runs."""
    lines = [f"complete seeds {sorted(r['seed'] for r in by_policy['bc'])}"]
    for p, rs in by_policy.items():
        parts = [p] + [f"{k} {_mean_std(_values(rs, k), len(rs))}" for k in METRICS]
        epochs = _values(rs, "epochs")
        if epochs:
            parts.append(f"epochs {min(epochs)}-{max(epochs)}{_count(len(epochs), len(rs))}")
        lines.append(", ".join(parts))
    for a, b in PAIRS:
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
    ap.add_argument("--hard-from", type=Path, help="an earlier output, for the csv runs' hard")
    ap.add_argument("--hard-states", type=int, help="the validation set's hard states")
    args = ap.parse_args(argv)
    if not args.ablate_dirs and not args.runs_csv:
        ap.error("give an ablate run dir or --runs-csv")
    if (args.hard_from is None) != (args.hard_states is None):
        ap.error("--hard-from and --hard-states go together")
    by_policy = table2_rows(args.ablate_dirs, args.runs_csv)
    lines = report(by_policy)
    if args.hard_from is not None:
        seeds, prior = read_hard(args.hard_from, args.hard_states)
        lines += ["hard-state accuracy, with the --hard-from runs:"]
        lines += report_hard(pooled_hard(by_policy, seeds, prior))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
