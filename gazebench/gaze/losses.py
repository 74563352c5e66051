"""Training losses of the gaze models and of gaze-weighted behavioural cloning.

Heatmap losses take maps of shape (B, 1, H, W) or (B, H, W) and average over the batch.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

# AGIL's KL loss adds this inside and under the log (Zhang et al. 2018; Atari-HEAD gaze code),
# as the MIT benchmark's KL does.
KL_EPS = 1e-10
PRED_KINDS = ("log_probs", "logits", "probs")


def _flat(maps: torch.Tensor) -> torch.Tensor:
    if maps.dim() not in (3, 4) or (maps.dim() == 4 and maps.shape[1] != 1):
        raise ValueError(f"expected heatmaps (B, 1, H, W) or (B, H, W), got {tuple(maps.shape)}")
    return maps.reshape(maps.shape[0], -1)


def spatial_probs(pred: torch.Tensor, pred_is: str = "log_probs") -> torch.Tensor:
    """(B, N) probabilities over pixels from log-probabilities, logits or unnormalised maps."""
    flat = _flat(pred).float()
    if pred_is == "log_probs":
        return flat.exp()
    if pred_is == "logits":
        return F.softmax(flat, dim=1)
    if pred_is == "probs":
        return flat / flat.sum(dim=1, keepdim=True).clamp(min=torch.finfo(flat.dtype).tiny)
    raise ValueError(f"pred_is must be one of {', '.join(PRED_KINDS)}, got {pred_is!r}")


def kl_loss(
    pred: torch.Tensor,
    target: torch.Tensor,
    pred_is: str = "log_probs",
    eps: float = KL_EPS,
) -> torch.Tensor:
    """KL(target || pred) over pixels, averaged over the batch (AGIL's gaze loss).

    pred: the gaze net's spatial log-softmax (`pred_is="log_probs"`, AGIL / T-Gaze), raw logits
    (`"logits"`), or a non-negative map such as a sigmoid heatmap (`"probs"`, divided by its
    sum). The target is divided by its sum. Per map,
    KL = sum_i Q_i * log(eps + Q_i / (P_i + eps)).
    """
    p = spatial_probs(pred, pred_is)
    q = _flat(target).float()
    q = q / q.sum(dim=1, keepdim=True).clamp(min=torch.finfo(q.dtype).tiny)
    return (q * torch.log(eps + q / (p + eps))).sum(dim=1).mean()


def fixation_nll(
    pred: torch.Tensor,
    fixation_map: torch.Tensor,
    pred_is: str = "probs",
    eps: float = KL_EPS,
) -> torch.Tensor:
    """The negative log-likelihood of the fixations under the predicted map as a density over
    pixels, averaged over each map's fixated pixels, then over the batch (nats per fixation).

    The maximum-likelihood objective of DeepGaze (Kuemmerer et al. 2016, "DeepGaze II"). Its
    optimum is the observers' own density, where a KL or MSE loss on blurred fixation maps has
    the blurred density as its optimum, which ranks fixations less well (AUC-Judd) than the
    density does. `fixation_map` is (B, 1, H, W) with the fixated pixels > 0 (weights are
    kept, so counts work too); a map with no fixation contributes nothing.
    """
    p = spatial_probs(pred, pred_is)
    f = _flat(fixation_map).float()
    per_map = f.sum(dim=1)
    has = per_map > 0
    if not bool(has.any()):
        return p.sum() * 0.0  # keeps the graph: a batch without fixations adds no gradient
    nll = -(f * torch.log(p + eps)).sum(dim=1)[has] / per_map[has]
    return nll.mean()


def mse_heatmap_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error between predicted and target heatmaps (the seed's regression loss)."""
    return F.mse_loss(_flat(pred).float(), _flat(target).float())


def focal_loss(
    logits: torch.Tensor,
    labels: torch.Tensor,
    alpha: float | None = 0.25,
    gamma: float = 2.0,
) -> torch.Tensor:
    """Focal loss (Lin et al. 2017), mean over the batch, for the 2-way difficulty head.

    FL = -alpha_t * (1 - p_t)^gamma * log(p_t), p_t the softmax probability of the true class.
    alpha_t = alpha for class 1 (hard states, the rare class) and 1 - alpha for class 0, as in
    Lin et al.'s binary form; alpha=None weights both classes by 1. gamma=0, alpha=None is plain
    cross-entropy. The defaults (0.25, 2) are the paper's.
    """
    if logits.dim() != 2:
        raise ValueError(f"logits must be (B, classes), got {tuple(logits.shape)}")
    labels = labels.long()
    log_pt = F.log_softmax(logits.float(), dim=1).gather(1, labels[:, None]).squeeze(1)
    loss = -((1.0 - log_pt.exp()) ** gamma) * log_pt
    if alpha is not None:
        loss = torch.where(labels == 1, alpha, 1.0 - alpha) * loss
    return loss.mean()


def hard_state_weights(is_hard: torch.Tensor, alpha: float) -> torch.Tensor:
    """TAGIL's per-sample weights: alpha for hard states, 1 for the others."""
    return torch.where(is_hard.bool(), float(alpha), 1.0)


def weighted_cross_entropy(
    logits: torch.Tensor, actions: torch.Tensor, weights: torch.Tensor
) -> torch.Tensor:
    """mean_i(w_i * CE(logits_i, action_i)), TAGIL's behavioural-cloning loss.

    `weights` is (B,), e.g. `hard_state_weights(is_hard, alpha)`. It is the mean of the
    weighted terms (not divided by the sum of weights), so alpha scales the hard states' share.
    """
    ce = F.cross_entropy(logits.float(), actions.long(), reduction="none")
    return (weights.to(ce.dtype) * ce).mean()


__all__ = [
    "KL_EPS",
    "fixation_nll",
    "focal_loss",
    "hard_state_weights",
    "kl_loss",
    "mse_heatmap_loss",
    "spatial_probs",
    "weighted_cross_entropy",
]
