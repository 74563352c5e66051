"""Behavioural cloning from Atari-HEAD-format demonstrations: BC, AGIL and TAGIL.

Read top to bottom: batches of cached demonstration rows, the (weighted) loss, validation
accuracy, the epoch loop with early stopping and checkpoints, ALE rollouts of the cloned
policy, and the throughput benchmark `bench_tagil`.

TAGIL's loss is a weighted cross-entropy: w = alpha (2 in the TAGIL paper) for states that
T-Gaze's difficulty head predicts hard, 1 otherwise. `bc` and `agil` use alpha = 1, plain
cross-entropy on the demonstrated action (computed here from the logits, not TorchRL's BCLoss,
which scores a sampled action).
"""

from __future__ import annotations

import copy
import logging
import math
import tempfile
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from gazebench.envs.atari import NUM_ALE_ACTIONS, make_atari_env, resize_frame
from gazebench.gaze.data.atari_cache import AtariHeadArrays
from gazebench.gaze.flow import farneback_flow, flow_features
from gazebench.gaze.losses import hard_state_weights, weighted_cross_entropy
from gazebench.gaze.saliency import itti_koch_saliency
from gazebench.models.bc_policy import GazeOutput, GazePredictor, ImitationPolicy
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import composer
from gazebench.runtime.metrics_log import MetricLogger
from gazebench.runtime.numerics import optimizer_step

log = logging.getLogger(__name__)
POLICY_MODES = ("sample", "greedy")
# T-Gaze's difficulty head is a 2-way softmax; a state is predicted hard when P(hard) > 1/2.
PREDICTED_HARD_P = 0.5


# -- data ------------------------------------------------------------------------------------
@dataclass
class Batch:
    frames: torch.Tensor  # (B, K, R, R) uint8 stacks
    flow: torch.Tensor | None  # (B, C, R, R) float32, only for a T-Gaze with branches
    saliency: torch.Tensor | None  # (B, 1, R, R) float32
    action: torch.Tensor  # (B,) int64, the demonstrated action
    hard: torch.Tensor  # (B,) bool: reaction time > 60 ms (the label, not the prediction)
    gaze: GazeOutput | None = None  # the frozen gaze net's outputs, when a GazeTable holds them

    def to(self, device: torch.device) -> Batch:
        def move(t: torch.Tensor | None) -> torch.Tensor | None:
            return None if t is None else t.to(device, non_blocking=True)

        gaze = self.gaze
        if gaze is not None:
            gaze = GazeOutput(move(gaze.mask), move(gaze.p_hard))
        tensors = (move(getattr(self, f.name)) for f in fields(self) if f.name != "gaze")
        return Batch(*tensors, gaze=gaze)


@dataclass
class GazeTable:
    """The frozen gaze net's outputs for the demonstration rows, computed once a run.

    The gaze net does not change while a policy trains and runs in eval mode (no dropout), so
    every epoch would otherwise recompute the same masks and P(hard): about two thirds of an
    agil or tagil epoch on a CPU. Kept on the CPU; a batch takes its rows (`Demos.batch`).
    """

    position: np.ndarray  # (max row + 1,) int64: row -> index into `mask`; -1 where absent
    mask: torch.Tensor  # (N, 1, R, R) float32 in [0, 1]
    p_hard: torch.Tensor | None  # (N, 1) float32 from T-Gaze's difficulty head, else None
    build_s: float = 0.0

    @property
    def nbytes(self) -> int:
        extra = 0 if self.p_hard is None else self.p_hard.numel() * self.p_hard.element_size()
        return self.mask.numel() * self.mask.element_size() + extra

    def lookup(self, rows: np.ndarray) -> GazeOutput:
        if rows.size and (rows.max() >= len(self.position) or (self.position[rows] < 0).any()):
            raise KeyError("GazeTable: rows outside the table (it holds the train and val rows)")
        index = torch.from_numpy(self.position[rows])
        return GazeOutput(self.mask[index], None if self.p_hard is None else self.p_hard[index])


class Demos:
    """Cached demonstration arrays and the train / validation rows (whole trial chains)."""

    def __init__(
        self,
        arrays: AtariHeadArrays,
        train_rows: np.ndarray,
        val_rows: np.ndarray,
        hard_threshold_ms: float | None = None,
    ):
        self.arrays = arrays
        self.train_rows = np.asarray(train_rows, dtype=np.int64)
        self.val_rows = np.asarray(val_rows, dtype=np.int64)
        # None: Atari-HEAD's 60 ms (the arrays' default)
        self.hard = arrays.hard() if hard_threshold_ms is None else arrays.hard(hard_threshold_ms)
        # where batches go (`train.device`: the policy's); the arrays stay memory-mapped on disk
        self.device = torch.device("cpu")
        # the frozen gaze net's outputs for these rows (`precompute_gaze`), or None
        self.gaze_table: GazeTable | None = None

    def batch(self, rows: np.ndarray, motion: bool, from_table: bool = True) -> Batch:
        """Rows' frames, actions and labels; flow and saliency with `motion` (the gaze net's
        other inputs), unless the gaze table already holds the net's outputs for them
        (`from_table=False` reads the arrays only, as the table's own build does)."""
        # Sorted rows read the memory-mapped arrays front to back; the loss is a mean, so the
        # order within a batch does not matter.
        rows = np.sort(rows)
        a = self.arrays
        flow = saliency = None
        table = self.gaze_table if from_table else None
        cached = None if table is None else table.lookup(rows)
        if motion and cached is None:
            flow = torch.from_numpy(np.asarray(a.flow[rows], dtype=np.float32))
            saliency = torch.from_numpy(np.asarray(a.saliency[rows], dtype=np.float32)[:, None])
        batch = Batch(
            frames=torch.from_numpy(np.ascontiguousarray(a.stacks(rows))),
            flow=flow,
            saliency=saliency,
            action=torch.from_numpy(np.asarray(a.action[rows], dtype=np.int64)),
            hard=torch.from_numpy(self.hard[rows]),
            gaze=cached,
        )
        return batch if self.device.type == "cpu" else batch.to(self.device)


# Where `bc.cache_gaze=auto` stops caching: a real Atari-HEAD game at 84 px (about 200k frames,
# 5.6 GB of float32 masks) computes them per batch instead; the synthetic sets (a few thousand
# frames, tens of MB) are cached.
GAZE_CACHE_AUTO_BYTES = 2 << 30
GAZE_CACHE_MODES = ("auto", True, False)


def gaze_table_bytes(demos: Demos, resolution: int) -> int:
    """What `precompute_gaze` would hold for the train and val rows (float32 masks)."""
    return (len(demos.train_rows) + len(demos.val_rows)) * (resolution * resolution + 1) * 4


def wants_gaze_table(mode: str | bool, demos: Demos, resolution: int) -> bool:
    """`bc.cache_gaze`: True always caches, False never, "auto" up to GAZE_CACHE_AUTO_BYTES."""
    if mode == "auto":
        return gaze_table_bytes(demos, resolution) <= GAZE_CACHE_AUTO_BYTES
    return bool(mode)


@torch.no_grad()
def precompute_gaze(gaze: GazePredictor, demos: Demos, batch_size: int) -> GazeTable:
    """Run the frozen gaze net once over the train and val rows (see `GazeTable`)."""
    t0 = time.perf_counter()
    rows = np.unique(np.concatenate([demos.train_rows, demos.val_rows]))
    if not rows.size:
        raise ValueError("precompute_gaze: no train or val rows")
    position = np.full(int(rows.max()) + 1, -1, dtype=np.int64)
    position[rows] = np.arange(len(rows))
    masks, hards = [], []
    for start in range(0, len(rows), batch_size):
        batch = demos.batch(rows[start : start + batch_size], gaze.needs_motion, from_table=False)
        out = gaze(batch.frames, batch.flow, batch.saliency)
        masks.append(out.mask.float().cpu())
        if out.p_hard is not None:
            hards.append(out.p_hard.float().cpu())
    return GazeTable(
        position=position,
        mask=torch.cat(masks),
        p_hard=torch.cat(hards) if hards else None,
        build_s=time.perf_counter() - t0,
    )


# -- loss ------------------------------------------------------------------------------------
def gaze_requirement(policy_cfg: DictConfig) -> str | None:
    """Which frozen gaze net a policy config needs: "tgaze" (it reads or weights by the
    predicted difficulty), "agil" (any Atari gaze net, for the gaze stream) or None."""
    if bool(policy_cfg.net.difficulty_input) or float(policy_cfg.hard_weight) != 1.0:
        return "tgaze"
    return "agil" if bool(policy_cfg.net.gaze_stream) else None


def forward(
    policy: ImitationPolicy,
    gaze: GazePredictor | None,
    frames: torch.Tensor,
    flow: torch.Tensor | None = None,
    saliency: torch.Tensor | None = None,
    cached: GazeOutput | None = None,
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """Action logits and, with a T-Gaze, its P(hard) (B, 1); the gaze net stays frozen.
    `cached`: the net's outputs for these frames from a GazeTable, instead of running it."""
    if gaze is None:
        return policy(frames), None
    out = cached if cached is not None else gaze(frames, flow, saliency)
    return policy(frames, out.mask, out.p_hard), out.p_hard


def bc_loss(
    logits: torch.Tensor,
    actions: torch.Tensor,
    p_hard: torch.Tensor | None,
    hard_weight: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """TAGIL's weighted cross-entropy and the per-sample weights it used.

    w = hard_weight where the difficulty head predicts hard (P(hard) > 0.5), 1 elsewhere; with
    no prediction (p_hard None) every weight is 1, plain behavioural cloning.
    """
    if p_hard is None:
        weights = torch.ones(len(actions), device=actions.device)
    else:
        weights = hard_state_weights(p_hard.reshape(-1) > PREDICTED_HARD_P, hard_weight)
    return weighted_cross_entropy(logits, actions, weights), weights


# -- validation ------------------------------------------------------------------------------
@torch.no_grad()
def evaluate(
    policy: ImitationPolicy,
    gaze: GazePredictor | None,
    demos: Demos,
    rows: np.ndarray,
    batch_size: int,
) -> dict[str, float]:
    """Top-1 action accuracy and cross-entropy on `rows` (the validation chains).

    `eval/accuracy_hard` is the accuracy on states whose reaction time says hard (the states
    TAGIL is meant to improve), left out when there are none.
    """
    was_training = policy.training
    policy.eval()
    motion = gaze is not None and gaze.needs_motion
    n = correct = hard_n = hard_correct = predicted_hard = 0
    ce_sum = 0.0
    for start in range(0, len(rows), batch_size):
        batch = demos.batch(rows[start : start + batch_size], motion)
        logits, p_hard = forward(policy, gaze, batch.frames, batch.flow, batch.saliency, batch.gaze)
        hit = logits.argmax(dim=1) == batch.action
        ce_sum += float(F.cross_entropy(logits.float(), batch.action, reduction="sum"))
        n += len(hit)
        correct += int(hit.sum())
        hard_n += int(batch.hard.sum())
        hard_correct += int(hit[batch.hard].sum())
        if p_hard is not None:
            predicted_hard += int((p_hard.reshape(-1) > PREDICTED_HARD_P).sum())
    policy.train(was_training)
    metrics = {"eval/accuracy": correct / n, "eval/loss": ce_sum / n}
    if hard_n:
        metrics["eval/accuracy_hard"] = hard_correct / hard_n
    if gaze is not None and gaze.has_difficulty:
        metrics["eval/predicted_hard_fraction"] = predicted_hard / n
    return metrics


# -- training --------------------------------------------------------------------------------
@dataclass
class BCState:
    """Where training stands; saved in every checkpoint so that a resumed run continues exactly."""

    epoch: int = 0
    samples: int = 0
    wall_s: float = 0.0
    best_accuracy: float = -math.inf  # of the best epoch by the monitored metric
    best_score: float = -math.inf  # the monitored metric, signed so that higher is better
    best_epoch: int = 0
    best_metrics: dict[str, float] = field(default_factory=dict)
    best_model: dict[str, torch.Tensor] | None = None
    epochs_since_best: int = 0
    stopped_early: bool = False

    # Plain data in a checkpoint (weights_only loading reads it in any process).
    def to_checkpoint(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_checkpoint(cls, data: dict[str, Any]) -> BCState:
        return cls(**data)


def train_epoch(
    policy: ImitationPolicy,
    gaze: GazePredictor | None,
    demos: Demos,
    optimizer: torch.optim.Optimizer,
    batch_size: int,
    hard_weight: float,
    generator: torch.Generator,
    epoch: int | None = None,
) -> dict[str, float]:
    """One pass over the training rows in a random order drawn from `generator`; `epoch`
    (1-based) names the step in a non-finite-loss error."""
    policy.train()
    rows = demos.train_rows
    order = rows[torch.randperm(len(rows), generator=generator).numpy()]
    motion = gaze is not None and gaze.needs_motion
    loss_sum = weight_sum = 0.0
    correct = hard = 0
    for start in range(0, len(order), batch_size):
        batch = demos.batch(order[start : start + batch_size], motion)
        logits, p_hard = forward(policy, gaze, batch.frames, batch.flow, batch.saliency, batch.gaze)
        loss, weights = bc_loss(logits, batch.action, p_hard, hard_weight)
        step = (
            f"epoch {epoch}, batch {start // batch_size + 1}"
            if epoch
            else f"batch {start // batch_size + 1}"
        )
        params = [p for group in optimizer.param_groups for p in group["params"]]
        loss_sum += optimizer_step(optimizer, loss, params, step) * len(weights)
        weight_sum += float(weights.sum())
        correct += int((logits.detach().argmax(dim=1) == batch.action).sum())
        if p_hard is not None:
            hard += int((p_hard.reshape(-1) > PREDICTED_HARD_P).sum())
    n = len(order)
    metrics = {
        "train/loss": loss_sum / n,
        "train/accuracy": correct / n,
        "train/mean_weight": weight_sum / n,
    }
    if gaze is not None and gaze.has_difficulty:
        metrics["train/predicted_hard_fraction"] = hard / n
    return metrics


def train(
    policy: ImitationPolicy,
    gaze: GazePredictor | None,
    demos: Demos,
    optimizer: torch.optim.Optimizer,
    bc: DictConfig,
    hard_weight: float,
    logger: MetricLogger,
    state: BCState,
    generator: torch.Generator,
    checkpoint: Callable[[BCState], None],
) -> dict[str, float]:
    """Epochs until `bc.epochs` or early stopping; returns the best epoch's metrics.

    Early stopping (Keras' EarlyStopping with restore_best_weights, as the TAGIL code uses it):
    unless `bc.patience` is None, training ends after `bc.patience` epochs in which the validation `bc.monitor` ("loss", the
    cross-entropy, or "accuracy") has not improved on the best by more than `bc.min_delta`;
    the best epoch's weights are kept in `state.best_model`. A checkpoint is written every
    `bc.checkpoint_every_epochs` epochs and at the end.
    """
    epochs, batch_size = int(bc.epochs), int(bc.batch_size)
    every, min_delta = int(bc.checkpoint_every_epochs), float(bc.min_delta)
    patience = None if bc.patience is None else int(bc.patience)  # None: no early stopping
    monitor = str(bc.monitor)
    sign = -1.0 if monitor == "loss" else 1.0  # higher score is better
    while state.epoch < epochs and not state.stopped_early:
        t0 = time.perf_counter()
        metrics = train_epoch(
            policy, gaze, demos, optimizer, batch_size, hard_weight, generator, state.epoch + 1
        )
        train_s = time.perf_counter() - t0
        metrics.update(evaluate(policy, gaze, demos, demos.val_rows, batch_size))
        state.epoch += 1
        state.samples += len(demos.train_rows)
        state.wall_s += time.perf_counter() - t0
        # early stopping on the monitored validation metric
        score = sign * metrics[f"eval/{monitor}"]
        if score > state.best_score + min_delta:
            state.best_score, state.best_epoch = score, state.epoch
            state.best_accuracy = metrics["eval/accuracy"]
            state.best_metrics = dict(metrics)
            state.best_model = copy.deepcopy(policy.state_dict())
            state.epochs_since_best = 0
        else:
            state.epochs_since_best += 1
            state.stopped_early = patience is not None and state.epochs_since_best >= patience
        metrics.update(
            {
                "train/epoch": state.epoch,
                "eval/best_accuracy": state.best_accuracy,
                "time/samples_per_s": len(demos.train_rows) / train_s,
                "time/epoch_s": time.perf_counter() - t0,
            }
        )
        logger.log(state.epoch, metrics)
        log.info(
            "epoch %d: train loss %.4f acc %.3f, val acc %.3f (best %.3f at epoch %d)",
            state.epoch,
            metrics["train/loss"],
            metrics["train/accuracy"],
            metrics["eval/accuracy"],
            state.best_accuracy,
            state.best_epoch,
        )
        if state.epoch % every == 0 or state.epoch >= epochs or state.stopped_early:
            checkpoint(state)
    if state.stopped_early and state.epoch < epochs:
        log.info(
            "early stop at epoch %d: no better validation %s for %d epochs; best epoch %d",
            state.epoch,
            monitor,
            patience,
            state.best_epoch,
        )
    return dict(state.best_metrics)


# -- ALE rollouts ----------------------------------------------------------------------------
@torch.no_grad()
def rollout_scores(
    policy: ImitationPolicy,
    gaze: GazePredictor | None,
    game: str,
    episodes: int,
    eval_cfg: DictConfig,
    resolution: int,
    frame_stack: int,
    flow_mode: str,
    seed: int,
    make_env: Callable[..., Any] = make_atari_env,
) -> dict[str, float]:
    """Game score of the cloned policy over `episodes` ALE episodes (the paper reports none).

    Episode k starts from `reset(seed=seed + k)` and ends at termination, truncation or
    `eval_cfg.max_steps` decisions; its score is the sum of the game's rewards. `make_env`
    takes `make_atari_env`'s arguments (tests pass a scripted env).

    Observations are preprocessed as the demonstrations were (`make_atari_env` shares
    `preprocess_frame` with the cache); a gaze net with flow and saliency branches also gets
    the flow between the stack's last two frames and the Itti-Koch saliency of the colour
    screen, as the cache computes them.
    """
    policy.eval()
    device = next(policy.parameters()).device
    env = make_env(
        game,
        frameskip=int(eval_cfg.frameskip),
        repeat_action_probability=float(eval_cfg.repeat_action_probability),
        full_action_space=True,
        frame_stack=frame_stack,
        resolution=resolution,
    )
    sampler = torch.Generator().manual_seed(seed)
    greedy = eval_cfg.policy_mode == "greedy"
    motion = gaze is not None and gaze.needs_motion
    scores, lengths = [], []
    try:
        for episode in range(episodes):
            obs, _ = env.reset(seed=seed + episode)
            score, steps, done = 0.0, 0, False
            while not done and steps < int(eval_cfg.max_steps):
                stack = np.asarray(obs)
                flow = saliency = None
                if motion:
                    f = flow_features(farneback_flow(stack[-2], stack[-1]), flow_mode)
                    flow = torch.from_numpy(f)[None].to(device)
                    rgb = resize_frame(env.unwrapped.ale.getScreenRGB(), resolution)
                    saliency = torch.from_numpy(itti_koch_saliency(rgb))[None, None].to(device)
                frames = torch.from_numpy(stack)[None].to(device)
                logits, _ = forward(policy, gaze, frames, flow, saliency)
                logits = logits.cpu()
                if greedy:
                    action = int(logits.argmax(dim=1))
                else:
                    probs = logits.float().softmax(dim=1)
                    action = int(torch.multinomial(probs, 1, generator=sampler))
                obs, reward, terminated, truncated, _ = env.step(action)
                score += float(reward)
                steps += 1
                done = terminated or truncated
            scores.append(score)
            lengths.append(steps)
    finally:
        env.close()
    return {
        "eval/score_mean": float(np.mean(scores)),
        "eval/score_std": float(np.std(scores)),
        "eval/episode_length": float(np.mean(lengths)),
        "eval/episodes": float(episodes),
    }


# -- benchmark -------------------------------------------------------------------------------
_BENCH_KEYS = ("policy", "batch_size", "resolution", "frames", "seconds", "threads", "seed")


def bench_tagil(params: DictConfig | Mapping[str, Any]) -> float:
    """train-tagil samples/s on the CPU: full training steps on a cached synthetic set.

    `params` holds `policy` (an imitation net: bc | agil | tagil, conf/imitation/),
    `batch_size`, `resolution`, `frames` (synthetic Atari-HEAD frames to write, untimed),
    `seconds` (the least time to measure), `threads` and `seed`. A step is what
    `train_epoch` does per batch: gather stacks from the memory-mapped cache, take the frozen
    gaze net's outputs from the run's GazeTable (an untrained AGIL net for agil, T-Gaze for
    tagil: the weights do not change the cost; `cache_gaze` false, or `bc.cache_gaze=false`
    in a run, runs the net and reads flow and saliency every batch instead), the policy's
    forward and backward, and Adam. The table's one-off build is outside the clock, as the
    data cache's is; `precompute_gaze` records its time.
    """
    from gazebench.gaze.data.atari_cache import AtariPreprocessSettings, load_or_build_cache
    from gazebench.gaze.data.atari_head import AtariHeadDataset
    from gazebench.gaze.data.atari_synth import write_atari_head_synth
    from gazebench.gaze.models import AGILGazeNet, TGaze

    p = OmegaConf.create(dict(params) if not isinstance(params, DictConfig) else params)
    missing = [k for k in _BENCH_KEYS if OmegaConf.select(p, k) is None]
    if missing:
        raise ConfigError(
            f"bench_tagil: missing {', '.join(missing)} (needs {', '.join(_BENCH_KEYS)})"
        )
    # train-tagil's own config for that net: the net, its loss weight and the optimiser
    with composer() as compose:
        tagil_cfg = compose("train_tagil", [f"imitation={p.policy}"])
    policy_cfg = tagil_cfg.imitation
    resolution, batch_size = int(p.resolution), int(p.batch_size)
    torch.set_num_threads(int(p.threads))
    torch.manual_seed(int(p.seed))
    need = gaze_requirement(policy_cfg)
    gaze = None if need is None else GazePredictor(TGaze() if need == "tgaze" else AGILGazeNet())
    policy = instantiate(policy_cfg.net)(
        in_frames=4, resolution=resolution, n_actions=NUM_ALE_ACTIONS
    )
    # the optimiser of train-tagil's config; its settings do not change the step's cost
    optimizer = instantiate(tagil_cfg.bc.optimizer)(policy.parameters())
    with tempfile.TemporaryDirectory(prefix="gazebench-bench-tagil-") as tmp:
        root = Path(tmp) / "data"
        write_atari_head_synth(
            root, "Breakout", trials=2, frames=max(1, int(p.frames) // 2), seed=int(p.seed)
        )
        settings = AtariPreprocessSettings(resolution=resolution, threads=int(p.threads))
        with AtariHeadDataset(root, "Breakout") as ds:
            arrays = load_or_build_cache(ds, Path(tmp) / "cache", settings)
        rows = np.flatnonzero(np.asarray(arrays.valid))
        demos = Demos(arrays, rows, rows[:0])
        if gaze is not None and bool(p.get("cache_gaze", True)):
            demos.gaze_table = precompute_gaze(gaze, demos, batch_size)
        generator = torch.Generator().manual_seed(int(p.seed))
        hard_weight = float(policy_cfg.hard_weight)
        train_epoch(policy, gaze, demos, optimizer, batch_size, hard_weight, generator)  # warm-up
        done, start = 0, time.perf_counter()
        while True:
            train_epoch(policy, gaze, demos, optimizer, batch_size, hard_weight, generator)
            done += len(rows)
            elapsed = time.perf_counter() - start
            if elapsed >= float(p.seconds):
                return done / elapsed


__all__ = [
    "BCState",
    "Batch",
    "Demos",
    "GAZE_CACHE_AUTO_BYTES",
    "GAZE_CACHE_MODES",
    "GazeTable",
    "POLICY_MODES",
    "bc_loss",
    "bench_tagil",
    "evaluate",
    "forward",
    "gaze_requirement",
    "gaze_table_bytes",
    "precompute_gaze",
    "rollout_scores",
    "train",
    "train_epoch",
    "wants_gaze_table",
]
