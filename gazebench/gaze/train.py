"""Training loops of the gaze models, read top to bottom: image heatmap models on SALICON-layout
data, and the Atari gaze nets (AGIL, T-Gaze with its difficulty head) on cached Atari-HEAD
arrays. `gazebench.tasks.train_gaze` builds the data and models from config and calls them.

Every epoch ends with a validation pass logged as `eval/...` (epoch 0 is the untrained model,
so a run of one epoch still shows whether validation loss fell) and frame | prediction |
target images in TensorBoard.

Class imbalance of the difficulty head (hard states are rare) is handled by SMOTE (Chawla et
al. 2002), `smote_increase` new hard samples per real one (10 in the TAGIL reference code's
T-Gaze training, `minority_increase`), in one of two places:

- `smote="temporal"` (T-Gaze's default, as the TAGIL reference code trains it): new hard
  samples interpolate the inputs (frames, flow, saliency, gaze map) of a hard row with a
  temporal neighbour in the same trial segment, x = (1 - lam) x_hard + lam x_neighbour,
  lam ~ U(0, 0.5), so the sample stays closer to the hard state whose label it takes. They
  train the whole net like real rows.
- `smote="feature"`: SMOTE in the difficulty head's feature space. At the start of each epoch
  the features of the hard training rows give each one its `smote_k_neighbors` nearest hard
  neighbours (as imbalanced-learn's SMOTE finds them); a new sample is a pair (i, j) and
  lam ~ U(0, 1). In its batch the pair's features are computed by the live encoder and mixed,
  f = (1 - lam) f(x_i) + lam f(x_j), then the head reads it. (Features frozen at the epoch's
  start let the head tell synthetic from real samples by their age alone: it learned
  "stale = hard" and called every real state easy.)
- `smote="none"`: the natural class balance.

Gaze IoU is reported in two definitions: `iou@0.3` (both maps min-max scaled, each thresholded
at 0.3; `gaze.metrics.iou_at`) and `iou_tagil`, the TAGIL reference code's (`iou_tagil`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch.utils.data import DataLoader, Dataset

from gazebench.gaze.data.atari_cache import AtariHeadArrays
from gazebench.gaze.losses import fixation_nll, focal_loss, kl_loss, mse_heatmap_loss
from gazebench.gaze.metrics import IOU_THRESHOLD, all_metrics
from gazebench.gaze.models import GazeModel, TGaze
from gazebench.runtime.metrics_log import MetricLogger
from gazebench.runtime.numerics import optimizer_step
from gazebench.runtime.seeding import rng_state, set_rng_state

IMAGE_LOSSES = ("mse", "kl", "nll")
SMOTE_MODES = ("none", "feature", "temporal")
# Metrics of all_metrics that mean something for probability maps of the Atari nets.
ATARI_GAZE_METRICS = ("kl", "cc", "nss", "auc_judd", "sim", f"iou@{IOU_THRESHOLD:g}")
# TAGIL's IoU: the target map (blurred gaze clipped to [0, 1]) above this is the gazed region.
TAGIL_IOU_TARGET_THRESHOLD = 0.3
# lam of temporal SMOTE is drawn from U(0, this): nearer the hard frame than its neighbour.
TEMPORAL_LAMBDA_MAX = 0.5

# (epoch, its metrics, the trainer's state after it: what `resume` takes to continue exactly)
EpochHook = Callable[[int, dict[str, float], dict[str, Any]], None]


def _trainer_state(
    epoch: int,
    optimizer: torch.optim.Optimizer,
    generators: dict[str, torch.Generator],
    np_rng: np.random.Generator | None = None,
) -> dict[str, Any]:
    """Plain data (weights_only loading reads it): the epoch, the optimizer, every random
    stream the loop draws from, and the process-wide ones (dropout draws from torch's)."""
    return {
        "epoch": int(epoch),
        "optimizer": optimizer.state_dict(),
        "generators": {k: g.get_state() for k, g in generators.items()},
        "np_rng": None if np_rng is None else np_rng.bit_generator.state,
        "rng": rng_state(),
    }


def _restore(
    resume: dict[str, Any] | None,
    optimizer: torch.optim.Optimizer,
    generators: dict[str, torch.Generator],
    np_rng: np.random.Generator | None = None,
) -> int:
    """Put a `_trainer_state` back; return the epoch it was taken after (0 without one)."""
    if resume is None:
        return 0
    optimizer.load_state_dict(resume["optimizer"])
    for k, g in generators.items():
        g.set_state(resume["generators"][k])
    if np_rng is not None:
        np_rng.bit_generator.state = resume["np_rng"]
    set_rng_state(resume["rng"])
    return int(resume["epoch"])


@dataclass(frozen=True)
class GazeTrainSettings:
    """How one train-gaze run trains (gaze_train.* in conf/train_gaze.yaml)."""

    epochs: int
    batch_size: int
    lr: float
    weight_decay: float
    images: int  # validation examples shown in TensorBoard per epoch
    seed: int
    device: torch.device = torch.device("cpu")  # where the model is; batches are moved there
    hflip: bool = False  # image models: mirror each training pair left-right with p = 0.5
    lr_schedule: str = "constant"  # constant | cosine (LR_SCHEDULES)
    shift: int = 0  # Atari models: translate each training sample by up to this many pixels


@dataclass(frozen=True)
class DifficultySettings:
    """T-Gaze's difficulty head (difficulty.* and smote in conf/train_gaze.yaml)."""

    hard_threshold_ms: float
    kl_weight: float
    focal_weight: float
    focal_alpha: float | None  # None: both classes weighted 1
    focal_gamma: float
    weight_decay: float
    smote: str
    smote_increase: float  # new hard samples per real hard training row
    smote_k_neighbors: int


class _Mean:
    """Means of named scores over batches, weighted by batch size, NaN batches left out."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, float] = {}

    def add(self, scores: dict[str, float], n: int) -> None:
        for k, v in scores.items():
            if math.isfinite(v):
                self.sums[k] = self.sums.get(k, 0.0) + v * n
                self.counts[k] = self.counts.get(k, 0.0) + n
            else:
                self.sums.setdefault(k, 0.0)
                self.counts.setdefault(k, 0.0)

    def means(self) -> dict[str, float]:
        return {k: self.sums[k] / self.counts[k] if self.counts[k] else math.nan for k in self.sums}


def _log_picture(
    logger: MetricLogger, result: tuple[dict[str, float], Any], epoch: int
) -> dict[str, float]:
    """Log a validation pass's frame | prediction | target picture; return its metrics."""
    metrics, picture = result
    if picture is not None:
        logger.image("gaze/val_frame_prediction_target", picture, epoch)
    return metrics


def side_by_side(frames: torch.Tensor, preds: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
    """(N, 3|1, H, W) frames and (N, 1, H, W) maps -> one (3, N*H, 3*W) image in [0, 1]: a row
    per example, frame | prediction | target. Maps are max-normalised for display."""

    def rgb(x: torch.Tensor) -> torch.Tensor:
        return x.expand(-1, 3, -1, -1) if x.shape[1] == 1 else x

    def scaled(m: torch.Tensor) -> torch.Tensor:
        peak = m.flatten(1).amax(dim=1).clamp(min=1e-12).view(-1, 1, 1, 1)
        return rgb(m / peak)

    rows = torch.cat([rgb(frames), scaled(preds), scaled(targets)], dim=3)  # (N, 3, H, 3W)
    return torch.cat(list(rows), dim=1).clamp(0, 1)


def _optimizer(model: GazeModel, settings: GazeTrainSettings, head_decay: float | None):
    if isinstance(model, TGaze) and head_decay is not None:
        groups = model.param_groups(head_decay)
        groups[0]["weight_decay"] = settings.weight_decay
    else:
        groups = [{"params": model.parameters(), "weight_decay": settings.weight_decay}]
    return torch.optim.Adam(groups, lr=settings.lr)


LR_SCHEDULES = ("constant", "cosine")


def epoch_lr(settings: GazeTrainSettings, epoch: int) -> float:
    """The learning rate of 1-based `epoch`: gaze_train.lr throughout (constant), or cosine
    decay from it at epoch 1 towards 0 after the last (Loshchilov & Hutter 2017, SGDR, without
    restarts), set once an epoch. A function of the epoch alone, so a resumed run sets the
    same rates as an uninterrupted one (extending gaze_train.epochs stretches the curve)."""
    if settings.lr_schedule == "constant":
        return settings.lr
    if settings.lr_schedule == "cosine":
        return settings.lr * 0.5 * (1.0 + math.cos(math.pi * (epoch - 1) / settings.epochs))
    raise ValueError(
        f"lr_schedule must be one of {', '.join(LR_SCHEDULES)}, got {settings.lr_schedule!r}"
    )


def _set_lr(optimizer: torch.optim.Optimizer, settings: GazeTrainSettings, epoch: int) -> float:
    """Sets every group's rate to epoch_lr (the constant schedule leaves them as built)."""
    lr = epoch_lr(settings, epoch)
    if settings.lr_schedule != "constant":
        for group in optimizer.param_groups:
            group["lr"] = lr
    return lr


# --- image heatmap models -------------------------------------------------------------------


def image_loss(
    name: str,
) -> Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]:
    """The loss (pred, heatmap, fixation_map) of an image heatmap model: MSE of the maps (the
    seed's), KL of the maps as distributions, or the fixations' negative log-likelihood."""
    if name == "mse":
        return lambda pred, target, _fixations: mse_heatmap_loss(pred, target)
    if name == "kl":
        return lambda pred, target, _fixations: kl_loss(pred, target, pred_is="probs")
    if name == "nll":
        return lambda pred, _target, fixations: fixation_nll(pred, fixations, pred_is="probs")
    raise ValueError(f"loss must be one of {', '.join(IMAGE_LOSSES)}, got {name!r}")


@torch.no_grad()
def evaluate_image_model(
    model: GazeModel,
    loader: DataLoader,
    loss_name: str,
    n_images: int = 0,
    device: torch.device | str = "cpu",
) -> tuple[dict[str, float], torch.Tensor | None]:
    """Validation loss and every saliency metric (`all_metrics`), as `eval/...`; and the
    side-by-side image of the first `n_images` examples."""
    model.eval()
    loss_fn = image_loss(loss_name)
    mean = _Mean()
    shown: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]] = []
    for batch in loader:
        image, heatmap, fixations = (t.to(device, non_blocking=True) for t in batch)
        pred = model(image)
        scores = {"loss": float(loss_fn(pred, heatmap, fixations))}
        scores.update(all_metrics(pred, heatmap, fixations))
        mean.add(scores, len(image))
        if sum(len(s[0]) for s in shown) < n_images:
            shown.append((image, pred, heatmap))
    picture = None
    if shown:
        frames, preds, targets = (
            torch.cat(parts)[:n_images].cpu() for parts in zip(*shown, strict=True)
        )
        picture = side_by_side(frames, preds, targets)
    return {f"eval/{k}": v for k, v in mean.means().items()}, picture


def train_image_model(
    model: GazeModel,
    train_set: Dataset,
    val_set: Dataset,
    loss_name: str,
    settings: GazeTrainSettings,
    logger: MetricLogger,
    on_epoch: EpochHook | None = None,
    reference: dict[str, float] | None = None,
    resume: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Train an image heatmap model; returns the last epoch's train and eval metrics.
    `reference`: fixed scores logged beside every validation (the observer's ceiling).
    `resume`: the trainer state of an epoch checkpoint (`on_epoch`'s third argument), from
    which training goes on exactly as if it had not stopped."""
    loss_fn = image_loss(loss_name)
    generator = torch.Generator().manual_seed(settings.seed)
    train_loader = DataLoader(
        train_set, batch_size=settings.batch_size, shuffle=True, generator=generator
    )
    val_loader = DataLoader(val_set, batch_size=settings.batch_size)
    optimizer = _optimizer(model, settings, None)
    # Its own stream, so that hflip=false draws exactly what it drew before the option existed.
    flips = torch.Generator().manual_seed(settings.seed + 1)

    def validate(epoch: int) -> dict[str, float]:
        result = evaluate_image_model(
            model, val_loader, loss_name, settings.images, settings.device
        )
        return {**_log_picture(logger, result, epoch), **(reference or {})}

    streams = {"shuffle": generator, "flips": flips}
    start = _restore(resume, optimizer, streams)
    metrics = dict(resume["metrics"]) if resume is not None else validate(0)
    if resume is None:
        logger.log(0, metrics)
    for epoch in range(start + 1, settings.epochs + 1):
        lr = _set_lr(optimizer, settings, epoch)
        # train
        model.train()
        t0, total, seen = time.perf_counter(), 0.0, 0
        for image, heatmap, fixations in train_loader:
            if settings.hflip:  # a mirrored view with its mirrored fixations is as likely
                flip = (torch.rand(len(image), generator=flips) < 0.5).view(-1, 1, 1, 1)
                image = torch.where(flip, image.flip(-1), image)
                heatmap = torch.where(flip, heatmap.flip(-1), heatmap)
                fixations = torch.where(flip, fixations.flip(-1), fixations)
            image = image.to(settings.device, non_blocking=True)
            heatmap = heatmap.to(settings.device, non_blocking=True)
            fixations = fixations.to(settings.device, non_blocking=True)
            loss = loss_fn(model(image), heatmap, fixations)
            step = f"epoch {epoch}, batch {seen // settings.batch_size + 1}"
            total += optimizer_step(optimizer, loss, model.parameters(), step) * len(image)
            seen += len(image)
        train_s = time.perf_counter() - t0
        # validate
        metrics = {
            "train/loss": total / max(seen, 1),
            "train/lr": lr,
            "time/epoch_s": train_s,
            "time/samples_per_s": seen / max(train_s, 1e-9),
            **validate(epoch),
        }
        logger.log(epoch, metrics)
        if on_epoch is not None:
            on_epoch(epoch, metrics, _trainer_state(epoch, optimizer, streams))
    return metrics


# --- Atari gaze nets ------------------------------------------------------------------------


@dataclass
class AtariGazeData:
    """Cached arrays and the rows of each split (rows with a gaze map)."""

    arrays: AtariHeadArrays
    train_rows: np.ndarray
    val_rows: np.ndarray
    val_fixations: np.ndarray  # (len(val_rows), R, R) bool: pixels holding a gaze sample
    hard: np.ndarray  # (len(arrays),) bool: reaction time above the threshold
    # (len(val_rows), R, R) bool: TAGIL's gazed region (`tagil_target_masks`), for iou_tagil
    val_tagil_masks: np.ndarray | None = None


@dataclass
class _Samples:
    """Training samples: real rows (j == i, lam == 0) and SMOTE-interpolated ones."""

    i: np.ndarray
    j: np.ndarray
    lam: np.ndarray
    hard: np.ndarray

    def __len__(self) -> int:
        return len(self.i)

    def take(self, idx: np.ndarray) -> _Samples:
        return _Samples(self.i[idx], self.j[idx], self.lam[idx], self.hard[idx])


def atari_inputs(
    arrays: AtariHeadArrays,
    rows: np.ndarray,
    other: np.ndarray | None = None,
    lam: np.ndarray | None = None,
    device: torch.device | str = "cpu",
) -> dict[str, torch.Tensor]:
    """Float tensors of rows: frames (B, K, R, R) in [0, 1], flow (B, C, R, R), saliency and
    gaze (B, 1, R, R); with `other` and `lam`, each is (1 - lam) x[rows] + lam x[other]."""

    def gather(r: np.ndarray) -> dict[str, np.ndarray]:
        order = np.argsort(r, kind="stable")  # sorted reads are faster on memory maps
        inv = np.empty_like(order)
        inv[order] = np.arange(len(order))
        s = r[order]
        return {
            "frames": (arrays.stacks(s).astype(np.float32) / 255.0)[inv],
            "flow": np.asarray(arrays.flow[s], dtype=np.float32)[inv],
            "saliency": np.asarray(arrays.saliency[s], dtype=np.float32)[inv][:, None],
            "gaze": np.asarray(arrays.gaze[s], dtype=np.float32)[inv][:, None],
        }

    x = gather(np.asarray(rows))
    if other is not None and lam is not None and np.any(lam > 0):
        y = gather(np.asarray(other))
        w = np.asarray(lam, dtype=np.float32).reshape(-1, 1, 1, 1)
        x = {k: (1.0 - w) * x[k] + w * y[k] for k in x}
    return {k: torch.from_numpy(np.ascontiguousarray(v)).to(device) for k, v in x.items()}


def random_shift(
    x: dict[str, torch.Tensor], pad: int, generator: torch.Generator
) -> dict[str, torch.Tensor]:
    """Translate each sample by (dy, dx), each drawn uniformly from [-pad, pad], the same for
    all its tensors (frames, flow, saliency and the gaze target move together), with the
    border pixels repeated into the gap: the random shift of RAD and DrQ (Laskin et al.
    2020; Kostrikov et al. 2020), which keeps a pixel net from memorising where things sit
    in a few training frames. Every tensor is (B, C, H, W)."""
    if pad <= 0:
        return x
    b = next(iter(x.values())).shape[0]
    offsets = torch.randint(0, 2 * pad + 1, (b, 2), generator=generator).tolist()
    out = {}
    for key, value in x.items():
        h, w = value.shape[-2:]
        padded = F.pad(value, (pad, pad, pad, pad), mode="replicate")
        out[key] = torch.stack(
            [padded[i, :, dy : dy + h, dx : dx + w] for i, (dy, dx) in enumerate(offsets)]
        )
    return out


def _forward(model: GazeModel, x: dict[str, torch.Tensor]):
    """(log_probs, difficulty_logits or None, features or None) of an AGIL or T-Gaze net;
    each reads the flow and saliency its branches need."""
    if model.has_difficulty:
        return model(x["frames"], x["flow"], x["saliency"])
    return model(x["frames"], x["flow"], x["saliency"]), None, None


def smote_count(n_hard: int, increase: float) -> int:
    """How many synthetic hard samples SMOTE adds: `increase` per real hard row."""
    return int(round(increase * n_hard)) if n_hard else 0


def smote_pairs(
    hard_features: np.ndarray, n_new: int, k_neighbors: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SMOTE (Chawla et al. 2002) as `n_new` pairs (i, j, lam) of rows of `hard_features`: i a
    random hard row, j one of its `k_neighbors` nearest hard neighbours (Euclidean, itself left
    out), lam ~ U(0, 1); the new sample is (1 - lam) x_i + lam x_j. With one hard row, j = i
    (copies); with none, or n_new = 0, there is nothing to pair."""
    hard_features = np.asarray(hard_features)
    n_hard = len(hard_features)
    empty = np.zeros(0, dtype=np.int64)
    if n_hard == 0 or n_new <= 0:
        return empty, empty, np.zeros(0, dtype=np.float32)
    i = rng.integers(n_hard, size=n_new)
    lam = rng.random(n_new).astype(np.float32)
    if n_hard == 1:
        return i, i.copy(), lam
    from sklearn.neighbors import NearestNeighbors

    k = min(k_neighbors, n_hard - 1)
    _, nn = NearestNeighbors(n_neighbors=k + 1).fit(hard_features).kneighbors(hard_features)
    j = nn[i, 1 + rng.integers(k, size=n_new)]  # column 0 is the row itself
    return i, j, lam


def temporal_neighbours(arrays: AtariHeadArrays) -> tuple[np.ndarray, np.ndarray]:
    """(prev_ok, next_ok): whether row r - 1 / r + 1 is in r's trial segment (same trial, and
    no change of a known episode id; the cache's segment rule)."""
    trial = np.asarray(arrays.trial_id)
    episode = np.asarray(arrays.episode_id)
    same = (trial[1:] == trial[:-1]) & ~(
        (episode[1:] != episode[:-1]) & (episode[1:] >= 0) & (episode[:-1] >= 0)
    )
    prev_ok = np.concatenate([[False], same])
    next_ok = np.concatenate([same, [False]])
    return prev_ok, next_ok


def temporal_smote(
    rows: np.ndarray,
    hard: np.ndarray,
    prev_ok: np.ndarray,
    next_ok: np.ndarray,
    increase: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """New hard samples (i, j, lam) among `rows`, `increase` per hard row: i a hard row, j its
    previous or next row in the same segment (and in `rows`), lam ~ U(0, 0.5)."""
    rows = np.asarray(rows)
    member = np.zeros(len(hard) + 1, dtype=bool)
    member[rows] = True
    is_hard = hard[rows]
    n_new = smote_count(int(is_hard.sum()), increase)
    candidates = rows[is_hard]
    has_prev = prev_ok[candidates] & member[np.maximum(candidates - 1, 0)]
    has_next = next_ok[candidates] & member[candidates + 1]
    usable = has_prev | has_next
    candidates, has_prev, has_next = candidates[usable], has_prev[usable], has_next[usable]
    empty = np.zeros(0, dtype=np.int64)
    if n_new <= 0 or not len(candidates):
        return empty, empty, np.zeros(0, dtype=np.float32)
    pick = rng.integers(len(candidates), size=n_new)
    i = candidates[pick]
    go_next = np.where(has_prev[pick] & has_next[pick], rng.random(n_new) < 0.5, has_next[pick])
    j = np.where(go_next, i + 1, i - 1)
    lam = rng.uniform(0.0, TEMPORAL_LAMBDA_MAX, size=n_new).astype(np.float32)
    return i, j, lam


@torch.no_grad()
def _features_of(
    model: TGaze, arrays: AtariHeadArrays, rows: np.ndarray, batch: int, device: torch.device
) -> np.ndarray:
    model.eval()
    out = []
    for s in range(0, len(rows), batch):
        x = atari_inputs(arrays, rows[s : s + batch], device=device)
        out.append(_forward(model, x)[2].cpu().numpy())
    return np.concatenate(out) if out else np.zeros((0, model.feature_dim), np.float32)


def _mixed_features(
    model: TGaze,
    arrays: AtariHeadArrays,
    rows_i: np.ndarray,
    rows_j: np.ndarray,
    lam: np.ndarray,
    device: torch.device | str,
) -> torch.Tensor:
    """(1 - lam) f(x_i) + lam f(x_j) from the live encoder (with gradient), each row once."""
    rows, inverse = np.unique(np.concatenate([rows_i, rows_j]), return_inverse=True)
    x = atari_inputs(arrays, rows, device=device)
    f = model.features(x["frames"], x["flow"], x["saliency"])
    n = len(rows_i)
    w = torch.from_numpy(lam).to(device)[:, None]
    fi = f[torch.from_numpy(inverse[:n]).to(device)]
    fj = f[torch.from_numpy(inverse[n:]).to(device)]
    return (1.0 - w) * fi + w * fj


def _atari_loss(
    log_probs: torch.Tensor,
    gaze: torch.Tensor,
    logits: torch.Tensor | None,
    hard: torch.Tensor,
    diff: DifficultySettings | None,
) -> tuple[torch.Tensor, dict[str, float]]:
    kl = kl_loss(log_probs, gaze)  # AGIL's KL, eps 1e-10
    if logits is None or diff is None:
        return kl, {"kl": kl.item()}
    fl = focal_loss(logits, hard, alpha=diff.focal_alpha, gamma=diff.focal_gamma)
    # 0.3*KL + 0.7*FL, TAGIL §3 (weights in config)
    return diff.kl_weight * kl + diff.focal_weight * fl, {"kl": kl.item(), "focal": fl.item()}


def iou_tagil(pred: torch.Tensor, target_mask: torch.Tensor) -> torch.Tensor:
    """Gaze IoU as the TAGIL reference code computes it (its `iou_metric`), per map (B,).

    The predicted region is where the predicted distribution `pred` (B, 1, H, W) exceeds the
    mean + std of the whole batch's predicted values (one threshold for the batch, as there);
    the target region `target_mask` (B, 1, H, W) bool is `tagil_target_masks`. Two empty
    regions score 0.
    """
    p = pred.double()
    a = p > p.mean() + p.std(correction=0)  # tf.reduce_std is the population std
    b = target_mask.bool()
    inter = (a & b).flatten(1).sum(dim=1).double()
    union = (a | b).flatten(1).sum(dim=1).double()
    return torch.where(union > 0, inter / union.clamp(min=1), torch.zeros_like(union))


@torch.no_grad()
def evaluate_atari_model(
    model: GazeModel,
    data: AtariGazeData,
    batch_size: int,
    diff: DifficultySettings | None,
    n_images: int = 0,
    device: torch.device | str = "cpu",
) -> tuple[dict[str, float], torch.Tensor | None]:
    """Validation: loss, gaze metrics (IoU@0.3, TAGIL's IoU, KL, CC, NSS, AUC-Judd, SIM) of the
    predicted distribution, and for T-Gaze difficulty accuracy, recall on hard states and the
    fraction predicted hard beside the true fraction."""
    model.eval()
    mean = _Mean()
    correct = hard_total = hard_found = predicted_hard = 0
    margins: list[torch.Tensor] = []  # hard minus easy logit, for the head's ROC AUC
    picture = None
    rows = data.val_rows
    for s in range(0, len(rows), batch_size):
        r = rows[s : s + batch_size]
        x = atari_inputs(data.arrays, r, device=device)
        log_probs, logits, _ = _forward(model, x)
        hard = torch.from_numpy(data.hard[r]).to(device)
        loss, parts = _atari_loss(log_probs, x["gaze"], logits, hard, diff)
        probs = log_probs.exp()
        fixations = torch.from_numpy(data.val_fixations[s : s + batch_size]).to(device)
        fixations = fixations.float()[:, None]
        scores = all_metrics(probs, x["gaze"], fixations)
        scores = {k: scores[k] for k in ATARI_GAZE_METRICS}
        if data.val_tagil_masks is not None:
            masks = torch.from_numpy(data.val_tagil_masks[s : s + batch_size]).to(device)
            scores["iou_tagil"] = float(iou_tagil(probs, masks[:, None]).mean())
        mean.add({"loss": float(loss), **parts, **scores}, len(r))
        if logits is not None:
            pred_hard = logits.argmax(dim=1).bool()
            correct += int((pred_hard == hard).sum())
            hard_total += int(hard.sum())
            hard_found += int((pred_hard & hard).sum())
            predicted_hard += int(pred_hard.sum())
            margins.append((logits[:, 1] - logits[:, 0]).float().cpu())
        if picture is None and n_images > 0:
            k = min(n_images, len(r))
            picture = side_by_side(x["frames"][:k, -1:].cpu(), probs[:k].cpu(), x["gaze"][:k].cpu())
    metrics = {f"eval/{k}": v for k, v in mean.means().items()}
    if diff is not None and len(rows):
        metrics["eval/difficulty_accuracy"] = correct / len(rows)
        metrics["eval/hard_recall"] = hard_found / hard_total if hard_total else math.nan
        metrics["eval/predicted_hard_fraction"] = predicted_hard / len(rows)
        metrics["eval/hard_fraction"] = hard_total / len(rows)
        metrics["eval/hard_auc"] = hard_auc(data.hard[rows], torch.cat(margins).numpy())
    return metrics, picture


def hard_auc(hard: np.ndarray, margin: np.ndarray) -> float:
    """ROC AUC of the difficulty head's hard-minus-easy logit against the hard labels: how
    well it ranks hard states above easy ones at any threshold (0.5 is chance, below 0.5 ranks
    them backwards), where hard_recall reads one threshold. NaN without both classes."""
    from sklearn.metrics import roc_auc_score

    hard = np.asarray(hard, dtype=bool)
    if hard.all() or not hard.any():
        return math.nan
    return float(roc_auc_score(hard, margin))


def train_atari_model(
    model: GazeModel,
    data: AtariGazeData,
    settings: GazeTrainSettings,
    diff: DifficultySettings | None,
    logger: MetricLogger,
    on_epoch: EpochHook | None = None,
    resume: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Train AGIL (KL) or T-Gaze (weighted KL + focal loss, optional SMOTE); returns the last
    epoch's train and eval metrics. `resume`: as in `train_image_model`."""
    rng = np.random.default_rng(settings.seed)
    optimizer = _optimizer(model, settings, diff.weight_decay if diff else None)
    real = _Samples(
        data.train_rows,
        data.train_rows,
        np.zeros(len(data.train_rows), dtype=np.float32),
        data.hard[data.train_rows],
    )
    smote = diff.smote if diff is not None else "none"
    neighbours = temporal_neighbours(data.arrays) if smote == "temporal" else None
    # Its own stream, and only with a shift, so that shift=0 draws (and resumes) as before.
    streams = {}
    if settings.shift > 0:
        streams["shifts"] = torch.Generator().manual_seed(settings.seed + 2)

    def validate(epoch: int) -> dict[str, float]:
        result = evaluate_atari_model(
            model, data, settings.batch_size, diff, settings.images, settings.device
        )
        return _log_picture(logger, result, epoch)

    start = _restore(resume, optimizer, streams, rng)
    metrics = dict(resume["metrics"]) if resume is not None else validate(0)
    if resume is None:
        logger.log(0, metrics)
    for epoch in range(start + 1, settings.epochs + 1):
        lr = _set_lr(optimizer, settings, epoch)
        t0 = time.perf_counter()
        # oversample hard states
        samples = real
        pair_i = pair_j = np.zeros(0, dtype=np.int64)  # feature SMOTE: rows of data.arrays
        pair_lam = np.zeros(0, dtype=np.float32)
        if smote == "temporal":
            i, j, lam = temporal_smote(
                data.train_rows, data.hard, *neighbours, diff.smote_increase, rng
            )
            samples = _Samples(
                np.concatenate([real.i, i]),
                np.concatenate([real.j, j]),
                np.concatenate([real.lam, lam]),
                np.concatenate([real.hard, np.ones(len(i), dtype=bool)]),
            )
        elif smote == "feature":
            hard_rows = data.train_rows[real.hard]
            features = _features_of(
                model, data.arrays, hard_rows, settings.batch_size, settings.device
            )
            a, b, pair_lam = smote_pairs(
                features,
                smote_count(len(hard_rows), diff.smote_increase),
                diff.smote_k_neighbors,
                rng,
            )
            pair_i, pair_j = hard_rows[a], hard_rows[b]
        samples = samples.take(rng.permutation(len(samples)))
        n_batches = max(1, math.ceil(len(samples) / settings.batch_size))
        pair_parts = np.array_split(np.arange(len(pair_lam)), n_batches)
        # train
        model.train()
        totals = _Mean()
        labels_seen = hard_seen = 0
        for b in range(n_batches):
            batch = samples.take(
                np.arange(b * settings.batch_size, min((b + 1) * settings.batch_size, len(samples)))
            )
            x = atari_inputs(data.arrays, batch.i, batch.j, batch.lam, device=settings.device)
            if "shifts" in streams:
                x = random_shift(x, settings.shift, streams["shifts"])
            log_probs, logits, _ = _forward(model, x)
            hard = torch.from_numpy(batch.hard).to(settings.device)
            part = pair_parts[b]
            if logits is not None and len(part):
                extra = model.difficulty_from_features(
                    _mixed_features(
                        model,
                        data.arrays,
                        pair_i[part],
                        pair_j[part],
                        pair_lam[part],
                        settings.device,
                    )
                )
                logits = torch.cat([logits, extra])
                hard = torch.cat(
                    [hard, torch.ones(len(extra), dtype=torch.bool, device=hard.device)]
                )
            loss, parts = _atari_loss(log_probs, x["gaze"], logits, hard, diff)
            step = f"epoch {epoch}, batch {b + 1}"
            value = optimizer_step(optimizer, loss, model.parameters(), step, parts)
            totals.add({"loss": value, **parts}, len(batch))
            labels_seen += len(hard)
            hard_seen += int(hard.sum())
        train_s = time.perf_counter() - t0
        # validate
        metrics = {f"train/{k}": v for k, v in totals.means().items()}
        metrics["train/lr"] = lr
        if diff is not None:
            metrics["train/hard_fraction"] = hard_seen / max(labels_seen, 1)
        metrics.update(
            {
                "time/epoch_s": train_s,
                "time/samples_per_s": len(samples) / max(train_s, 1e-9),
                **validate(epoch),
            }
        )
        logger.log(epoch, metrics)
        if on_epoch is not None:
            on_epoch(epoch, metrics, _trainer_state(epoch, optimizer, streams, rng))
    return metrics


def _val_points(labels_by_trial: dict[int, Any], arrays: AtariHeadArrays, rows: np.ndarray):
    """(n, gaze points (K, 2) in R x R map pixels) of each cached row, from its trial's
    `AtariHeadLabels` matched by frame id."""
    from gazebench.envs.atari import ATARI_FRAME_HEIGHT, ATARI_FRAME_WIDTH
    from gazebench.gaze.heatmap import rescale_points

    r = int(arrays.frames.shape[-1])
    index = {
        tid: {fid: k for k, fid in enumerate(labels.frame_ids)}
        for tid, labels in labels_by_trial.items()
    }
    trial_ids = np.asarray(arrays.trial_id)[rows]
    frame_ids = np.asarray(arrays.frame_id)[rows]
    for n, (tid, fid) in enumerate(zip(trial_ids, frame_ids, strict=True)):
        labels = labels_by_trial[int(tid)]
        yield (
            n,
            rescale_points(
                labels.gaze(index[int(tid)][str(fid)]),
                (ATARI_FRAME_WIDTH, ATARI_FRAME_HEIGHT),
                (r, r),
            ),
        )


def atari_fixation_maps(
    labels_by_trial: dict[int, Any], arrays: AtariHeadArrays, rows: np.ndarray
) -> np.ndarray:
    """(len(rows), R, R) bool maps of the pixels holding a gaze sample (for NSS and AUC-Judd),
    from each trial's `AtariHeadLabels` matched to the cached rows by frame id."""
    r = int(arrays.frames.shape[-1])
    maps = np.zeros((len(rows), r, r), dtype=bool)
    for n, pts in _val_points(labels_by_trial, arrays, rows):
        col = np.clip(np.floor(pts[:, 0]).astype(int), 0, r - 1)
        row = np.clip(np.floor(pts[:, 1]).astype(int), 0, r - 1)
        maps[n, row, col] = True
    return maps


# TAGIL reference code's gaze map at 84 px: a filled circle of radius 1 px per gaze sample,
# blurred by a 17 x 17 Gaussian (OpenCV's sigma for that size), summed and clipped to [0, 1].
_TAGIL_MAP_PX, _TAGIL_BLUR_PX, _TAGIL_DOT_RADIUS_PX = 84, 17, 1


def tagil_target_masks(
    labels_by_trial: dict[int, Any], arrays: AtariHeadArrays, rows: np.ndarray
) -> np.ndarray:
    """(len(rows), R, R) bool: TAGIL's gazed region, its raw clipped gaze map above 0.3.

    The raw map is built as the TAGIL reference code builds its targets (not our
    sum-normalised one): per gaze sample a filled circle of radius 1 px, blurred by a 17 x 17
    Gaussian, the blurs summed and clipped to [0, 1]; at R != 84 px both sizes scale by R / 84.
    """
    import cv2

    r = int(arrays.frames.shape[-1])
    scale = r / _TAGIL_MAP_PX
    ksize = max(1, int(round(_TAGIL_BLUR_PX * scale)) // 2 * 2 + 1)
    radius = max(1, int(round(_TAGIL_DOT_RADIUS_PX * scale)))
    dot = np.zeros((2 * radius + 1, 2 * radius + 1), np.float32)
    cv2.circle(dot, (radius, radius), radius, 1.0, -1)
    masks = np.zeros((len(rows), r, r), dtype=bool)
    for n, pts in _val_points(labels_by_trial, arrays, rows):
        col = np.floor(pts[:, 0]).astype(int)
        row = np.floor(pts[:, 1]).astype(int)
        inside = (col >= 0) & (col < r) & (row >= 0) & (row < r)
        counts = np.zeros((r, r), np.float32)
        np.add.at(counts, (row[inside], col[inside]), 1.0)
        dots = cv2.filter2D(counts, -1, dot, borderType=cv2.BORDER_CONSTANT)
        raw = cv2.GaussianBlur(dots, (ksize, ksize), 0)  # OpenCV's default border, as there
        masks[n] = np.clip(raw, 0.0, 1.0) > TAGIL_IOU_TARGET_THRESHOLD
    return masks


__all__ = [
    "ATARI_GAZE_METRICS",
    "AtariGazeData",
    "DifficultySettings",
    "GazeTrainSettings",
    "IMAGE_LOSSES",
    "SMOTE_MODES",
    "TAGIL_IOU_TARGET_THRESHOLD",
    "atari_fixation_maps",
    "atari_inputs",
    "evaluate_atari_model",
    "evaluate_image_model",
    "hard_auc",
    "image_loss",
    "iou_tagil",
    "side_by_side",
    "random_shift",
    "smote_count",
    "smote_pairs",
    "tagil_target_masks",
    "temporal_neighbours",
    "temporal_smote",
    "train_atari_model",
    "train_image_model",
]
