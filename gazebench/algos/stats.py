"""Statistics for ablation tables: mean ± std, bootstrap CIs, IQM, Welch's t-test and Holm.

A cell's scores are a (runs × episodes) matrix: one row per seed, one column per eval
episode (eval episode k gets the same layout in every run, so a column is a stratum). Without
per-episode scores (BC accuracy, a gaze net's IoU, PPO's train window) the matrix has one
column. The interval estimates follow rliable (Agarwal et al. 2021, "Deep RL at the Edge of
the Statistical Precipice"): the interquartile mean (IQM) over all runs × episodes, and
percentile-bootstrap CIs that resample whole runs (a run's episodes share its seed).

TAGIL's Table 2 compares BC, AGIL and TAGIL by accuracy over repeated runs (mean ± std) and
tests TAGIL against AGIL; Welch's test does not assume the two groups share a variance. A table
with several comparisons reports Holm–Bonferroni adjusted p-values (Holm 1979).
"""

from __future__ import annotations

import math
import warnings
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


def t_interval(values: Sequence[float], ci: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): the mean and its Student-t interval over the values (e.g. seeds);
    NaN bounds for fewer than two values."""
    v = np.asarray(values, dtype=np.float64)
    m = float(v.mean())
    if len(v) < 2:
        return m, math.nan, math.nan
    h = float(stats.t.ppf(0.5 + ci / 2, len(v) - 1) * v.std(ddof=1) / math.sqrt(len(v)))
    return m, m - h, m + h


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values (Holm 1979), in the input order.

    The k-th smallest of m p-values becomes max over j <= k of (m - j + 1) * p_(j), capped at
    1. Rejecting where the adjusted p < alpha controls the family-wise error rate at alpha.
    NaN p-values (a test that could not run) stay NaN and do not count towards m.
    """
    p = np.asarray(pvalues, dtype=np.float64)
    out = np.full(len(p), math.nan)
    finite = np.flatnonzero(np.isfinite(p))
    m = len(finite)
    order = finite[np.argsort(p[finite], kind="stable")]
    running = 0.0
    for k, i in enumerate(order):
        running = max(running, min(1.0, (m - k) * p[i]))
        out[i] = running
    return out.tolist()


def score_matrix(runs: Sequence[Sequence[float]]) -> np.ndarray:
    """Runs (one list of per-episode scores each) as a (runs × episodes) float matrix.

    Runs with any non-finite score are left out. If the runs have different numbers of
    episodes, each run is reduced to its mean (a one-column matrix), so no run weighs more.
    """
    rows = [np.asarray(r, dtype=np.float64) for r in runs]
    rows = [r for r in rows if r.size and np.isfinite(r).all()]
    if not rows:
        return np.zeros((0, 1))
    if len({r.size for r in rows}) > 1:
        return np.array([[r.mean()] for r in rows])
    return np.stack(rows)


def _rliable():
    """rliable's `library` and `metrics`, with absl's log handler kept off borrowed streams.

    rliable imports absl, whose handler binds `sys.stderr` as it is at import time, and closes
    that stream whenever logging is reconfigured (Hydra's dictConfig closes every handler)
    unless it is `sys.stderr` at that moment. Imported while a harness (pytest's capture, a
    notebook) had swapped `sys.stderr`, it would later close the harness's file. Pointing it at
    the process's own stderr, which absl never closes, keeps its messages and closes nothing.
    """
    import sys

    from absl import logging as absl_logging
    from rliable import library as rly
    from rliable import metrics as rm

    absl_logging.get_absl_handler().python_handler.stream = sys.__stderr__
    return rly, rm


def interval_estimates(
    scores: np.ndarray, ci: float = 0.95, reps: int = 2000, seed: int = 0
) -> dict[str, float]:
    """Mean and IQM of a (runs × episodes) matrix with percentile-bootstrap CIs over runs.

    The point estimates are rliable's (`aggregate_mean`, and `aggregate_iqm` over all seeds ×
    episodes). The bootstrap resamples whole runs (rows) with replacement, as rliable's
    stratified bootstrap resamples runs within a task: the episodes of one run share its
    seed's luck, so they are resampled together. (Handing rliable the episodes as its task
    columns would resample seeds independently per episode, and give CIs as narrow as if every
    episode came from its own seed.) With fewer than two runs the CIs are NaN: resampling one
    run says nothing about seed variance.
    """
    _, rm = _rliable()

    scores = np.asarray(scores, dtype=np.float64)
    nan = {k: math.nan for k in ("mean", "mean_lo", "mean_hi", "iqm", "iqm_lo", "iqm_hi")}
    if scores.ndim != 2 or scores.shape[0] == 0:
        return nan
    out = {"mean": float(rm.aggregate_mean(scores)), "iqm": float(rm.aggregate_iqm(scores))}
    n = scores.shape[0]
    if n < 2:
        return {**nan, **out}
    rows = np.random.default_rng(seed).integers(0, n, size=(int(reps), n))
    samples = scores[rows]  # (reps, runs, episodes)
    means = samples.reshape(len(rows), -1).mean(axis=1)
    iqms = np.array([rm.aggregate_iqm(x) for x in samples])
    alpha = (1.0 - float(ci)) / 2.0
    (mean_lo, mean_hi), (iqm_lo, iqm_hi) = (
        np.quantile(v, [alpha, 1.0 - alpha]) for v in (means, iqms)
    )
    return {
        **out,
        "mean_lo": float(mean_lo),
        "mean_hi": float(mean_hi),
        "iqm_lo": float(iqm_lo),
        "iqm_hi": float(iqm_hi),
    }


def difference_ci(
    a: Sequence[float], b: Sequence[float], ci: float = 0.95, reps: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """mean(a) - mean(b) and its percentile bootstrap CI, each group resampled on its own.

    (difference, low, high); NaN bounds when a group has fewer than two values.
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    diff = float(a.mean() - b.mean()) if len(a) and len(b) else math.nan
    if len(a) < 2 or len(b) < 2:
        return diff, math.nan, math.nan
    if np.ptp(a) == 0 and np.ptp(b) == 0:  # every resample gives the same difference
        return diff, diff, diff

    def statistic(x: np.ndarray, y: np.ndarray, axis: int = -1) -> np.ndarray:
        return x.mean(axis=axis) - y.mean(axis=axis)

    res = stats.bootstrap(
        (a, b),
        statistic,
        n_resamples=int(reps),
        confidence_level=float(ci),
        method="percentile",
        vectorized=True,
        rng=np.random.default_rng(seed),
    )
    return diff, float(res.confidence_interval.low), float(res.confidence_interval.high)


def _satterthwaite_df(terms: Sequence[float], sizes: Sequence[int]) -> float:
    """Welch-Satterthwaite df of a sum of variance terms w_i^2 s_i^2 / n_i of groups of n_i."""
    return sum(terms) ** 2 / sum(t * t / (n - 1) for t, n in zip(terms, sizes, strict=True))


def contrast_test(
    groups: Sequence[Sequence[float]],
    weights: Sequence[float],
    ci: float = 0.95,
    reps: int = 2000,
    seed: int = 0,
) -> tuple[float, float, float, float, float]:
    """A linear contrast L = sum_i w_i mean(g_i) of independent groups, e.g. an interaction
    (a - b at one level of a factor) - (a - b at another) with weights (1, -1, -1, 1).

    (L, CI low, CI high, t, p): a percentile bootstrap CI, each group resampled on its own, and
    t = L / sqrt(sum w_i^2 s_i^2 / n_i) with Welch-Satterthwaite degrees of freedom, two-sided
    (for two groups and weights (1, -1), Welch's t-test). NaN where a group has < 2 values.
    """
    arrays = [np.asarray(g, dtype=np.float64) for g in groups]
    if len(arrays) != len(weights) or any(len(a) == 0 for a in arrays):
        return (math.nan,) * 5
    value = float(sum(w * a.mean() for w, a in zip(weights, arrays, strict=True)))
    if any(len(a) < 2 for a in arrays):
        return value, math.nan, math.nan, math.nan, math.nan
    terms = [w * w * a.var(ddof=1) / len(a) for w, a in zip(weights, arrays, strict=True)]
    var = sum(terms)
    if var == 0:
        return value, value, value, math.nan, math.nan
    df = _satterthwaite_df(terms, [len(a) for a in arrays])
    t = value / math.sqrt(var)
    p = float(2 * stats.t.sf(abs(t), df))
    rng = np.random.default_rng(seed)
    boot = sum(
        w * rng.choice(a, size=(int(reps), len(a))).mean(axis=1)
        for w, a in zip(weights, arrays, strict=True)
    )
    lo, hi = np.percentile(boot, [50 * (1 - ci), 50 * (1 + ci)])
    return value, float(lo), float(hi), float(t), p


def _effect_and_spread(
    groups: Sequence[Sequence[float]], weights: Sequence[float]
) -> tuple[float, list[float]] | None:
    """|L| = |sum_i w_i mean(g_i)| and each group's w_i^2 s_i^2; None with < 2 values a group."""
    arrays = [np.asarray(g, dtype=np.float64) for g in groups]
    if len(arrays) != len(weights) or any(len(a) < 2 for a in arrays):
        return None
    effect = abs(float(sum(w * a.mean() for w, a in zip(weights, arrays, strict=True))))
    return effect, [w * w * float(a.var(ddof=1)) for w, a in zip(weights, arrays, strict=True)]


def _power_at(effect: float, spread: Sequence[float], n: int, alpha: float) -> float:
    """Power of the two-sided Welch-Satterthwaite test of a contrast of size `effect` whose
    groups' w_i^2 s_i^2 are `spread`, at n per group (`contrast_power`)."""
    var = sum(spread) / n
    df = _satterthwaite_df([s / n for s in spread], [n] * len(spread))
    crit = stats.t.ppf(1 - alpha / 2, df)
    ncp = effect / math.sqrt(var)
    p = float(stats.nct.sf(crit, df, ncp) + stats.nct.cdf(-crit, df, ncp))
    if not math.isfinite(p):  # scipy's nct gives NaN far in its tail, where T ~ N(ncp, 1)
        p = float(stats.norm.sf(crit - ncp) + stats.norm.cdf(-crit - ncp))
    return p


def contrast_power(
    groups: Sequence[Sequence[float]], weights: Sequence[float], n: int, alpha: float = 0.05
) -> float:
    """Power of `contrast_test`'s two-sided test of L = sum_i w_i mean(g_i) at level `alpha`
    with `n` seeds a group, were the true L and each group's standard deviation what `groups`
    show: P(|T| > t_crit), T noncentral t with noncentrality |L| / sqrt(sum w_i^2 s_i^2 / n)
    and the Welch-Satterthwaite df at n. For two groups of equal spread this is the pooled
    two-sample t-test's power (statsmodels' TTestIndPower). NaN where a group has < 2 values
    or nothing varies."""
    found = _effect_and_spread(groups, weights)
    if found is None or n < 2 or sum(found[1]) == 0:
        return math.nan
    return _power_at(*found, n, alpha)


def seeds_for_power(
    groups: Sequence[Sequence[float]],
    weights: Sequence[float],
    power: float = 0.8,
    alpha: float = 0.05,
    max_n: int = 1000,
) -> float:
    """The fewest seeds a group at which `contrast_power` reaches `power`: how many seeds an
    unresolved comparison would need, were the true difference and spreads the observed ones.
    A planning figure for the next run, not evidence: it is uncorrected for the family's other
    tests, and the observed difference and spreads are themselves noisy. NaN where a group has
    < 2 values, L = 0, or no n <= `max_n` is enough; 2 where nothing varies and L != 0."""
    found = _effect_and_spread(groups, weights)
    if found is None or found[0] == 0 or not math.isfinite(found[0]):
        return math.nan
    effect, spread = found
    if sum(spread) == 0:
        return 2.0
    if not _power_at(effect, spread, max_n, alpha) >= power:
        return math.nan
    lo, hi = 2, max_n  # power grows with n: the smallest n with enough, by bisection
    while lo < hi:
        mid = (lo + hi) // 2
        lo, hi = (lo, mid) if _power_at(effect, spread, mid, alpha) >= power else (mid + 1, hi)
    return float(lo)


def bootstrap_band(
    curves: np.ndarray, ci: float = 0.95, reps: int = 1000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs of (runs × steps) curves and a percentile bootstrap CI band per step.

    NaN entries (no finished episode yet in that window) are ignored at that step; a step with
    fewer than two finite values gets NaN bounds.
    """
    x = np.asarray(curves, dtype=np.float64)
    finite = np.isfinite(x)
    count = finite.sum(axis=0)
    with np.errstate(invalid="ignore"):
        mean = np.where(count > 0, np.nansum(x, axis=0) / np.maximum(count, 1), np.nan)
    lo = np.full(x.shape[1], np.nan)
    hi = np.full(x.shape[1], np.nan)
    if x.shape[0] >= 2:
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, x.shape[0], size=(int(reps), x.shape[0]))
        sample = x[idx]  # reps × runs × steps
        ok = np.isfinite(sample)
        n = ok.sum(axis=1)
        means = np.where(n > 0, np.where(ok, sample, 0.0).sum(axis=1) / np.maximum(n, 1), np.nan)
        alpha = (1.0 - float(ci)) / 2.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN steps
            q = np.nanquantile(means, [alpha, 1.0 - alpha], axis=0)
        enough = count >= 2
        lo[enough], hi[enough] = q[0][enough], q[1][enough]
    return mean, lo, hi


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


__all__ = [
    "bootstrap_band",
    "contrast_power",
    "contrast_test",
    "difference_ci",
    "holm",
    "interval_estimates",
    "mean_std_table",
    "score_matrix",
    "seeds_for_power",
    "welch_ttest",
]
