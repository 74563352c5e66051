"""Statistics for ablation tables: mean ± std per group and Welch's t-test between groups.

TAGIL's Table 2 compares BC, AGIL and TAGIL by accuracy over repeated runs (mean ± std) and
tests TAGIL against AGIL; Welch's test does not assume the two groups share a variance.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats


def welch_ttest(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Welch's two-sided t-test of mean(a) != mean(b): (t statistic, p-value).

    t = (mean_a - mean_b) / sqrt(var_a / n_a + var_b / n_b), sample variances (ddof 1), with
    the Welch-Satterthwaite degrees of freedom. Each group needs at least two values.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if len(a) < 2 or len(b) < 2:
        raise ValueError(f"welch_ttest needs >= 2 values per group, got {len(a)} and {len(b)}")
    result = stats.ttest_ind(a, b, equal_var=False)
    return float(result.statistic), float(result.pvalue)


def mean_std_table(
    rows: Iterable[Mapping[str, Any]], group_keys: Sequence[str], metric: str
) -> list[dict[str, Any]]:
    """One row per distinct combination of `group_keys`, in order of first appearance:
    the group's keys, `metric`, `n`, `mean` and `std` (sample std, ddof 1; NaN when n = 1).

    Rows without the metric (or with None, a non-finite value in metrics.jsonl) are not
    counted; a group left with no values gets n = 0 and NaN mean and std.
    """
    groups: dict[tuple[Hashable, ...], list[float]] = {}
    for row in rows:
        key = tuple(row[k] for k in group_keys)
        values = groups.setdefault(key, [])
        value = row.get(metric)
        if value is not None:
            values.append(float(value))
    table = []
    for key, values in groups.items():
        x = np.asarray(values, dtype=np.float64)
        table.append(
            {
                **dict(zip(group_keys, key, strict=True)),
                "metric": metric,
                "n": len(x),
                "mean": float(x.mean()) if len(x) else math.nan,
                "std": float(x.std(ddof=1)) if len(x) > 1 else math.nan,
            }
        )
    return table


__all__ = ["mean_std_table", "welch_ttest"]
