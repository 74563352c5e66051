"""Saliency metrics, as the MIT/Tübingen saliency benchmark defines them.

Definitions follow Bylinskii et al. 2019, "What do different evaluation metrics tell us about
saliency models?" (TPAMI), and the benchmark's reference MATLAB code (`code_forMetrics`),
including its normalisations and its `eps` placement. Where a map makes a metric undefined
(a constant map has no standard deviation) this module says what it returns.

Every metric takes a predicted map `pred` and a ground truth, as numpy arrays or torch tensors
of shape (H, W), (B, H, W) or (B, 1, H, W). It returns a 0-d tensor for one map and a (B,)
tensor of per-map scores for a batch, computed in float64. `all_metrics` averages a batch.

- `target`: a continuous fixation heatmap (blurred fixations), for KL, CC, SIM, IoU, SSIM, MSE;
- `fixation_map`: a binary map of fixated pixels (any value > 0 is a fixation), for NSS, AUC;
- `other_map`: a binary map of the fixations of *other* images, for shuffled AUC.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from pytorch_msssim import ssim as _msssim_ssim

ArrayLike = np.ndarray | torch.Tensor

# The benchmark's KL adds this inside and under the log (MATLAB's `eps` there; 1e-10 is the
# value the Python ports and AGIL's KL loss use).
KL_EPS = 1e-10
# IoU@0.3: the threshold the gaze issue and TAGIL use for gaze-object alignment.
IOU_THRESHOLD = 0.3
# SSIM's Gaussian window (Wang et al. 2004): 11 px, sigma 1.5, shrunk for maps smaller than that.
SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
# AUC-Borji and sAUC: 100 random splits of negatives, thresholds every 0.1 of the min-max scaled
# map (MIT `AUC_Borji.m`, `AUC_shuffled.m` defaults).
AUC_SPLITS = 100
AUC_STEP = 0.1
AUC_SEED = 0
# sAUC's negatives come from the fixations of this many other images (Borji et al. 2013 and MIT
# `AUC_shuffled.m` use 10 random other images).
SAUC_OTHER_IMAGES = 10


def _maps(x: ArrayLike) -> tuple[torch.Tensor, bool]:
    """Any accepted input -> (B, H, W) float64 tensor, and whether it was a single map."""
    if isinstance(x, torch.Tensor):
        t = x.detach().to(device="cpu", dtype=torch.float64)
    else:  # a copy: numpy views may be flipped (negative strides) or read-only (broadcast)
        t = torch.from_numpy(np.array(x, dtype=np.float64, order="C"))
    if t.dim() == 2:
        return t.unsqueeze(0), True
    if t.dim() == 3:
        return t, False
    if t.dim() == 4 and t.shape[1] == 1:
        return t[:, 0], False
    raise ValueError(f"expected a map (H, W), (B, H, W) or (B, 1, H, W), got {tuple(t.shape)}")


def _pair(pred: ArrayLike, target: ArrayLike) -> tuple[torch.Tensor, torch.Tensor, bool]:
    p, single = _maps(pred)
    t, _ = _maps(target)
    if p.shape != t.shape:
        raise ValueError(f"pred {tuple(p.shape)} and target {tuple(t.shape)} differ in shape")
    return p, t, single


def _out(scores: torch.Tensor, single: bool) -> torch.Tensor:
    return scores[0] if single else scores


def _sum_normalise(m: torch.Tensor) -> torch.Tensor:
    """Each map divided by its sum; an all-zero map stays zero (as `if any(map)` in MIT code)."""
    s = m.sum(dim=(1, 2), keepdim=True)
    return torch.where(s != 0, m / torch.where(s != 0, s, 1.0), m)


def _minmax_normalise(m: torch.Tensor) -> torch.Tensor:
    """Each map scaled to [0, 1]; a constant map becomes all zeros."""
    lo = m.amin(dim=(1, 2), keepdim=True)
    span = m.amax(dim=(1, 2), keepdim=True) - lo
    return torch.where(span > 0, (m - lo) / torch.where(span > 0, span, 1.0), torch.zeros_like(m))


def _standardise(m: torch.Tensor) -> torch.Tensor:
    """(m - mean) / std with MATLAB's `std` (N - 1); a constant map becomes all zeros."""
    flat = m.flatten(1)
    mean = flat.mean(dim=1).view(-1, 1, 1)
    std = flat.std(dim=1, correction=1).view(-1, 1, 1) if flat.shape[1] > 1 else None
    if std is None:
        return torch.zeros_like(m)
    return torch.where(std > 0, (m - mean) / torch.where(std > 0, std, 1.0), torch.zeros_like(m))


def kl_divergence(pred: ArrayLike, target: ArrayLike, eps: float = KL_EPS) -> torch.Tensor:
    """KL(target || pred) of the two maps read as distributions (lower is better).

    P = pred / sum(pred), Q = target / sum(target),
    KL = sum_i Q_i * log(eps + Q_i / (P_i + eps))      (MIT `KLdiv.m`).
    """
    p, t, single = _pair(pred, target)
    p, q = _sum_normalise(p), _sum_normalise(t)
    return _out((q * torch.log(eps + q / (p + eps))).sum(dim=(1, 2)), single)


def cc(pred: ArrayLike, target: ArrayLike) -> torch.Tensor:
    """Pearson's linear correlation coefficient of the two maps, in [-1, 1].

    CC = cov(P, Q) / (sigma(P) * sigma(Q))      (MIT `CC.m`: `corr2` of the standardised maps).
    A constant map has no correlation to measure; CC is 0 then (MIT code gives NaN).
    """
    p, t, single = _pair(pred, target)
    n = p[0].numel()
    if n < 2:
        return _out(torch.zeros(p.shape[0], dtype=torch.float64), single)
    # With N - 1 standardisation, sum_i z(P)_i z(Q)_i = (N - 1) * r.
    return _out((_standardise(p) * _standardise(t)).sum(dim=(1, 2)) / (n - 1), single)


def nss(pred: ArrayLike, fixation_map: ArrayLike) -> torch.Tensor:
    """Normalized Scanpath Saliency: the mean standardised prediction at fixated pixels.

    P' = (P - mean(P)) / std(P)  (std with N - 1, as MATLAB's `std` in MIT `NSS.m`),
    NSS = (1 / N_fix) * sum_{i fixated} P'_i.
    A constant prediction scores 0 (chance); a map with no fixations scores NaN (undefined).
    """
    p, f, single = _pair(pred, fixation_map)
    fixated = (f > 0).to(torch.float64)
    n_fix = fixated.sum(dim=(1, 2))
    total = (_standardise(p) * fixated).sum(dim=(1, 2))
    return _out(torch.where(n_fix > 0, total / n_fix.clamp(min=1), math.nan), single)


def _auc_judd_one(s: np.ndarray, fixated: np.ndarray) -> float:
    if not fixated.any():
        return math.nan
    s_fix, s_other = s[fixated], s[~fixated]
    if s_other.size == 0:
        return 1.0
    # One ROC point per distinct saliency value at a fixation, swept from high to low:
    # TP rate = fixated pixels at or above it / N_fix, FP rate = other pixels at or above it /
    # N_other (MIT `AUC_Judd.m`). Equal values form one point; MIT's random jitter breaks such
    # ties instead, and this is the tie-free curve it approximates.
    thresholds = np.unique(s_fix)[::-1]
    s_fix_sorted, s_other_sorted = np.sort(s_fix), np.sort(s_other)
    tp = (s_fix.size - np.searchsorted(s_fix_sorted, thresholds, side="left")) / s_fix.size
    fp = (s_other.size - np.searchsorted(s_other_sorted, thresholds, side="left")) / s_other.size
    tp = np.concatenate([[0.0], tp, [1.0]])
    fp = np.concatenate([[0.0], fp, [1.0]])
    return float(np.sum(np.diff(fp) * (tp[1:] + tp[:-1]) / 2.0))  # trapezoid rule


def auc_judd(pred: ArrayLike, fixation_map: ArrayLike) -> torch.Tensor:
    """AUC-Judd: area under the ROC curve of the prediction as a classifier of fixated pixels.

    Thresholds are the prediction's values at the fixations; at threshold t,
    TPR(t) = |{fixated i : P_i >= t}| / N_fix,  FPR(t) = |{non-fixated i : P_i >= t}| / N_other,
    and AUC = trapezoid area of (FPR, TPR) from (0, 0) to (1, 1)      (MIT `AUC_Judd.m`).
    A map with no fixations scores NaN.
    """
    p, f, single = _pair(pred, fixation_map)
    p_np, fixated = p.numpy(), (f > 0).numpy()
    scores = [_auc_judd_one(p_np[i].ravel(), fixated[i].ravel()) for i in range(p_np.shape[0])]
    return _out(torch.tensor(scores, dtype=torch.float64), single)


def _split_aucs(s_fix: np.ndarray, negatives: np.ndarray, step: float, top: float) -> np.ndarray:
    """Trapezoid AUC of each split (row of `negatives`) on thresholds 0, step, 2 step, ...

    TPR(t) = |{s_fix >= t}| / N_fix and FPR(t) = |{negatives of the split >= t}| / N_neg, swept
    from the highest threshold down, between (0, 0) and (1, 1) (MIT `AUC_Borji.m`'s loop; a
    threshold above every value adds only (0, 0) points, so one grid up to `top` serves all
    splits).
    """
    thresholds = np.arange(int(np.floor(top / step + 1e-9)) + 1) * step  # ascending
    n_levels = len(thresholds)
    tp = (s_fix.size - np.searchsorted(np.sort(s_fix), thresholds, side="left")) / s_fix.size
    n_splits, n_neg = negatives.shape
    # A value's level: how many thresholds it reaches (>= 1, since every value is >= 0).
    levels = np.searchsorted(thresholds, negatives, side="right")
    hist = np.zeros((n_splits, n_levels + 1))
    np.add.at(hist, (np.repeat(np.arange(n_splits), n_neg), levels.ravel()), 1.0)
    # fp[:, k] = share of a split's negatives at or above thresholds[k]
    fp = np.cumsum(hist[:, ::-1], axis=1)[:, ::-1][:, 1:] / n_neg
    # Descending thresholds, framed by (0, 0) and (1, 1) as in the MIT code.
    tp = np.concatenate([[0.0], tp[::-1], [1.0]])
    fp = np.concatenate([np.zeros((n_splits, 1)), fp[:, ::-1], np.ones((n_splits, 1))], axis=1)
    return np.sum(np.diff(fp, axis=1) * (tp[1:] + tp[:-1]) / 2.0, axis=1)


def _auc_sampled_one(
    s: np.ndarray,
    fixated: np.ndarray,
    other: np.ndarray | None,
    n_splits: int,
    step: float,
    seed: int,
) -> float:
    if not fixated.any():
        return math.nan
    s = _minmax_normalise(torch.from_numpy(s).view(1, 1, -1))[0, 0].numpy()
    s_fix = s[fixated]
    # A fresh stream per map: a map's score does not depend on its place in the batch.
    rng = np.random.default_rng(seed)
    if other is None:
        # AUC-Borji: per split, N_fix pixels uniformly at random, with replacement.
        negatives = s[rng.integers(0, s.size, size=(n_splits, s_fix.size))]
    else:
        # sAUC: per split, min(N_fix, N_other) of the other images' fixated pixels, without
        # replacement.
        candidates = np.flatnonzero(other)
        if candidates.size == 0:
            return math.nan
        n_neg = min(s_fix.size, candidates.size)
        picks = np.stack([rng.permutation(candidates.size)[:n_neg] for _ in range(n_splits)])
        negatives = s[candidates[picks]]
    top = float(max(s_fix.max(), negatives.max()))
    return float(_split_aucs(s_fix, negatives, step, top).mean())


def _check_auc_args(n_splits: int, step: float) -> None:
    if int(n_splits) < 1 or not 0.0 < float(step) <= 1.0:
        raise ValueError(f"n_splits={n_splits}, step={step}: need n_splits >= 1, 0 < step <= 1")


def auc_borji(
    pred: ArrayLike,
    fixation_map: ArrayLike,
    n_splits: int = AUC_SPLITS,
    step: float = AUC_STEP,
    seed: int = AUC_SEED,
) -> torch.Tensor:
    """AUC-Borji: the ROC area of the prediction separating fixated pixels from pixels drawn
    uniformly at random (Borji et al. 2013; MIT `AUC_Borji.m`).

    P is min-max scaled to [0, 1]. For each of `n_splits` splits, N_fix pixel indices are drawn
    uniformly, with replacement, over the whole map; at thresholds t = 0, step, 2 step, ...,
    TPR(t) = |{fixated i : P_i >= t}| / N_fix,  FPR(t) = |{drawn j : P_j >= t}| / N_fix,
    the split's AUC is the trapezoid area from (0, 0) to (1, 1), and the score their mean.
    Draws come from `numpy.random.default_rng(seed)`, anew for each map:
    `rng.integers(0, H * W, size=(n_splits, N_fix))` indexes the row-major flattened map.
    A constant prediction scores 0.5; a map with no fixations NaN.
    """
    _check_auc_args(n_splits, step)
    p, f, single = _pair(pred, fixation_map)
    p_np, fixated = p.numpy(), (f > 0).numpy()
    scores = [
        _auc_sampled_one(p_np[i].ravel(), fixated[i].ravel(), None, n_splits, step, seed)
        for i in range(p_np.shape[0])
    ]
    return _out(torch.tensor(scores, dtype=torch.float64), single)


def sauc(
    pred: ArrayLike,
    fixation_map: ArrayLike,
    other_map: ArrayLike,
    n_splits: int = AUC_SPLITS,
    step: float = AUC_STEP,
    seed: int = AUC_SEED,
) -> torch.Tensor:
    """Shuffled AUC: as AUC-Borji, but the negatives are fixated pixels of *other* images
    (`other_map` > 0), so a centre bias shared by all images earns nothing (Zhang et al. 2008,
    SUN; Borji et al. 2013; MIT `AUC_shuffled.m`).

    Per split, min(N_fix, N_other) of the N_other pixels fixated in `other_map` are drawn
    without replacement: `rng.permutation(N_other)[:n]` for each split in turn, with
    `rng = numpy.random.default_rng(seed)` anew for each map, indexing those pixels in
    row-major order; FPR(t) is the share of them at or above t. A map with no fixations, or an
    empty `other_map`, scores NaN.
    """
    _check_auc_args(n_splits, step)
    p, f, single = _pair(pred, fixation_map)
    _, o, _ = _pair(pred, other_map)
    p_np, fixated, other = p.numpy(), (f > 0).numpy(), (o > 0).numpy()
    scores = [
        _auc_sampled_one(
            p_np[i].ravel(), fixated[i].ravel(), other[i].ravel(), n_splits, step, seed
        )
        for i in range(p_np.shape[0])
    ]
    return _out(torch.tensor(scores, dtype=torch.float64), single)


def other_fixation_maps(fixation_map: ArrayLike, n_other: int = SAUC_OTHER_IMAGES) -> torch.Tensor:
    """sAUC's `other_map` for each map of a batch: the union of the fixation maps of the next
    `n_other` maps of the batch (cyclically, never the map itself), as (B, H, W) 0/1 float64.

    MIT's code takes 10 random other images; the next ones of a batch are a fixed choice, so
    validation scores repeat. A batch of one map has no other map: all zeros (sAUC NaN).
    """
    f, _ = _maps(fixation_map)
    fixated = f > 0
    out = torch.zeros_like(fixated)
    for k in range(1, min(int(n_other), fixated.shape[0] - 1) + 1):
        out |= torch.roll(fixated, shifts=-k, dims=0)
    return out.to(torch.float64)


def sim(pred: ArrayLike, target: ArrayLike) -> torch.Tensor:
    """Similarity (histogram intersection) of the two maps read as distributions, in [0, 1].

    Each map is min-max scaled to [0, 1] and then divided by its sum (MIT `SIM.m` does both),
    SIM = sum_i min(P_i, Q_i).
    """
    p, t, single = _pair(pred, target)
    p, q = _sum_normalise(_minmax_normalise(p)), _sum_normalise(_minmax_normalise(t))
    return _out(torch.minimum(p, q).sum(dim=(1, 2)), single)


def iou_at(pred: ArrayLike, target: ArrayLike, threshold: float = IOU_THRESHOLD) -> torch.Tensor:
    """IoU of the two maps binarised at `threshold` after min-max scaling each to [0, 1].

    A = {i : P'_i >= t}, B = {i : Q'_i >= t}, IoU = |A ∩ B| / |A ∪ B|, where P' and Q' are
    min-max scaled (a non-negative map with a zero pixel is then simply max-scaled). A constant
    map binarises to the empty set; two empty sets score 0 (nothing aligned).
    """
    p, t, single = _pair(pred, target)
    a, b = _minmax_normalise(p) >= threshold, _minmax_normalise(t) >= threshold
    inter = (a & b).sum(dim=(1, 2)).to(torch.float64)
    union = (a | b).sum(dim=(1, 2)).to(torch.float64)
    return _out(torch.where(union > 0, inter / union.clamp(min=1), 0.0), single)


def ssim(pred: ArrayLike, target: ArrayLike, data_range: float = 1.0) -> torch.Tensor:
    """Structural similarity (Wang et al. 2004) via `pytorch_msssim`, maps taken as in [0, 1].

    SSIM = mean over windows of ((2 mu_p mu_q + C1)(2 sigma_pq + C2)) /
    ((mu_p^2 + mu_q^2 + C1)(sigma_p^2 + sigma_q^2 + C2)), C1 = (0.01 L)^2, C2 = (0.03 L)^2,
    L = `data_range`, with an 11-px Gaussian window (sigma 1.5), shrunk to the largest odd
    size that fits maps smaller than 11 px.
    """
    p, t, single = _pair(pred, target)
    side = min(p.shape[1], p.shape[2])
    win = min(SSIM_WINDOW, side if side % 2 else side - 1)
    # Its Gaussian filtering runs in float32: 2-3x faster than float64 on CPU (oneDNN), and
    # within 1e-8 of it for maps in [0, 1] (tests/test_gaze_metrics.py).
    scores = _msssim_ssim(
        p.unsqueeze(1).float(),
        t.unsqueeze(1).float(),
        data_range=data_range,
        size_average=False,
        win_size=max(win, 1),
        win_sigma=SSIM_SIGMA,
    )
    return _out(scores.to(torch.float64), single)


def mse(pred: ArrayLike, target: ArrayLike) -> torch.Tensor:
    """Mean squared error per map, MSE = (1 / N) * sum_i (P_i - Q_i)^2 (the seed's loss)."""
    p, t, single = _pair(pred, target)
    return _out(((p - t) ** 2).mean(dim=(1, 2)), single)


def all_metrics(
    pred: ArrayLike,
    target_heatmap: ArrayLike,
    fixation_map: ArrayLike,
    iou_threshold: float = IOU_THRESHOLD,
    other_map: ArrayLike | None = None,
) -> dict[str, float]:
    """Every metric, each averaged over the batch (NaN scores, i.e. maps without fixations,
    are left out of the fixation-based means). Keys: mse, ssim, kl, cc, nss, auc_judd,
    auc_borji, sauc, sim, iou@<threshold>. sAUC's negatives are `other_map`, by default the
    other maps of the batch (`other_fixation_maps`)."""
    if other_map is None:
        other_map = other_fixation_maps(fixation_map)
        if _maps(fixation_map)[1]:  # a single map came in: its other map is unbatched too
            other_map = other_map[0]
    scores = {
        "mse": mse(pred, target_heatmap),
        "ssim": ssim(pred, target_heatmap),
        "kl": kl_divergence(pred, target_heatmap),
        "cc": cc(pred, target_heatmap),
        "nss": nss(pred, fixation_map),
        "auc_judd": auc_judd(pred, fixation_map),
        "auc_borji": auc_borji(pred, fixation_map),
        "sauc": sauc(pred, fixation_map, other_map),
        "sim": sim(pred, target_heatmap),
        f"iou@{iou_threshold:g}": iou_at(pred, target_heatmap, iou_threshold),
    }
    return {name: float(torch.nanmean(value.reshape(-1))) for name, value in scores.items()}


__all__ = [
    "all_metrics",
    "auc_borji",
    "auc_judd",
    "cc",
    "iou_at",
    "kl_divergence",
    "mse",
    "nss",
    "other_fixation_maps",
    "sauc",
    "sim",
    "ssim",
]
