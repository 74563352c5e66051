"""PPO (Schulman et al. 2017) over TorchRL: Collector, GAE, ClipPPOLoss and Adam.

`train` is the whole loop, readable top to bottom like CleanRL's ppo_atari.py, but a function
that tests call in-process. Its parts are marked `# rollout`, `# advantages`, `# update`.
"""

from __future__ import annotations

import functools
import logging
import math
import signal
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import EnvBase
from torchrl.modules import set_recurrent_mode
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value.functional import generalized_advantage_estimate

from gazebench.algos.pipeline import PipelinedCollector, can_pipeline
from gazebench.algos.ppo_env import BLIND_KEY, memory_carry_of
from gazebench.envs.subproc import WorkerDied
from gazebench.models.policy import ActorCritic
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.metrics_log import MetricLogger
from gazebench.runtime.numerics import optimizer_step
from gazebench.runtime.seeding import rng_state, set_rng_state
from gazebench.runtime.validate import require_choice, require_int, require_number

log = logging.getLogger(__name__)

VALUE_LOSSES = ("l2", "l1", "smooth_l1")
ADVANTAGE_NORMS = ("minibatch", "batch", "none")
LR_SCHEDULES = ("constant", "linear")
# Keys a minibatch needs; dropping the rest (e.g. next/pixels) halves what each index copies.
_MINIBATCH_KEYS = (
    "pixels",
    "gaze",
    "features",  # backbone.frozen=true: in place of the pixels
    "action",
    "action_log_prob",
    "advantage",
    "value_target",
    "state_value",
)


EPISODE_WINDOW = 100  # train metrics average over the last this many episodes


@dataclass
class PPOState:
    """Counters that, with the weights, optimiser and RNG states, define where a run is."""

    update: int = 0
    frames: int = 0
    wall_s: float = 0.0
    collect_s: float = 0.0  # rollout: env steps, policy forward, the gaze transform
    update_s: float = 0.0  # advantages and the PPO epochs
    worker_restarts: int = 0  # env worker processes that died and were replaced
    # memory policies: each env's `is_init` and recurrent state at the next rollout's start
    memory_carry: dict | None = None
    episodes: deque = field(default_factory=lambda: deque(maxlen=EPISODE_WINDOW))

    # A checkpoint holds plain data (numbers, a list of dicts), which weights_only loading
    # reads in any process, whatever it has imported.
    def to_checkpoint(self) -> dict[str, Any]:
        return {
            **{f.name: getattr(self, f.name) for f in fields(self)},
            "episodes": list(self.episodes),
        }

    @classmethod
    def from_checkpoint(cls, data: dict[str, Any]) -> PPOState:
        episodes = deque(data.get("episodes", ()), maxlen=EPISODE_WINDOW)
        return cls(**{**data, "episodes": episodes})


def validate_algo(cfg: DictConfig) -> None:
    """Every `algo.*` value, once, with one-line errors (train-ppo's and bench's validate)."""
    require_int(cfg, "algo.rollout_steps", minimum=1)
    require_int(cfg, "algo.minibatch_size", minimum=1)
    require_int(cfg, "algo.epochs", minimum=1)
    require_number(cfg, "algo.lr.start", low=0.0, low_inclusive=False)
    require_choice(cfg, "algo.lr.kind", LR_SCHEDULES)
    require_number(cfg, "algo.gamma", 0.0, 1.0)
    require_number(cfg, "algo.gae_lambda", 0.0, 1.0)
    require_number(cfg, "algo.clip_epsilon", low=0.0, low_inclusive=False)
    require_number(cfg, "algo.entropy_coef", low=0.0)
    require_number(cfg, "algo.value_coef", low=0.0)
    require_number(cfg, "algo.max_grad_norm", low=0.0, low_inclusive=False)
    require_number(cfg, "algo.adam_eps", low=0.0, low_inclusive=False)
    require_choice(cfg, "algo.value_loss", VALUE_LOSSES)
    require_choice(cfg, "algo.advantage_norm", ADVANTAGE_NORMS)
    frames_per_batch = cfg.env.num_envs * cfg.algo.rollout_steps
    memory = OmegaConf.select(cfg, "policy.memory", default="none")
    if memory not in (None, "none") and cfg.algo.minibatch_size % cfg.algo.rollout_steps:
        raise ConfigError(
            f"algo.minibatch_size={cfg.algo.minibatch_size}: with policy.memory={memory} PPO "
            f"trains on whole rollout segments, so it must be a multiple of "
            f"algo.rollout_steps={cfg.algo.rollout_steps}"
        )
    if cfg.algo.minibatch_size > frames_per_batch:
        raise ConfigError(
            f"algo.minibatch_size={cfg.algo.minibatch_size}: must be <= "
            f"env.num_envs*algo.rollout_steps={frames_per_batch}"
        )
    validate_compile(cfg)


def make_loss(ac: ActorCritic, algo: DictConfig) -> ClipPPOLoss:
    """ClipPPOLoss with SB3's terms: l2 is value_coef * MSE, entropy is -entropy_coef * H.

    It leaves the advantage as given: `minibatch_loss` normalises it as SB3 does. `algo` is
    checked by `validate_algo`, at compose time.
    """
    return ClipPPOLoss(
        ac.actor,
        ac.critic,
        clip_epsilon=algo.clip_epsilon,
        entropy_coeff=algo.entropy_coef,
        critic_coeff=algo.value_coef,
        loss_critic_type=algo.value_loss,
        normalize_advantage=False,
    )


def normalize_advantage(advantage: torch.Tensor) -> torch.Tensor:
    """(A - mean) / (std + 1e-8), std with Bessel's correction, as SB3's PPO.train.

    TorchRL's own normalize_advantage divides by std.clamp_min(1e-6) instead, which differs
    wherever a minibatch's advantages are (nearly) all equal.
    """
    if advantage.numel() <= 1:  # SB3 GH #325: no normalising a minibatch of one
        return advantage
    return (advantage - advantage.mean()) / (advantage.std() + 1e-8)


def minibatch_loss(
    loss_module: ClipPPOLoss, ac: ActorCritic, mb: TensorDictBase, normalize: bool
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """One minibatch's total loss, policy + value + entropy as in SB3, and what is logged.

    The encoder runs once and both heads read its `hidden`, like SB3's shared features extractor.
    """
    mb = ac.encoder(mb)
    if normalize:
        mb["advantage"] = normalize_advantage(mb["advantage"])
    out = loss_module(mb)
    loss = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
    # SB3's approx_kl, mean((r - 1) - log r) (Schulman's k3), from TorchRL's mean(-log r), mean(r).
    kl = out["mean_ratio"] - 1.0 + out["kl_approx"]
    terms = {
        "policy": out["loss_objective"].detach(),
        "value": out["loss_critic"].detach(),
        "entropy": out["entropy"],
        "kl": kl,
        "clip": out["clip_fraction"],
    }
    return loss, terms


def compiled_minibatch_loss(
    loss_module: ClipPPOLoss, ac: ActorCritic, normalize: bool
) -> Callable[[TensorDictBase], tuple[torch.Tensor, dict[str, torch.Tensor]]]:
    """`minibatch_loss` through torch.compile (inductor): the encoder, both heads and the
    clipped loss as one graph, whose backward is compiled with it (`train.compile=true`).

    The same arithmetic in fused kernels: losses and gradients equal the eager ones to float
    rounding (tests/test_ppo.py), and one seed still gives one run. On 2 Zen 5 cores the
    NatureCNN train step at minibatch 64 took 11% less time, 13% with weighted fusion
    (docs/results/bench). The first minibatch pays the compile (seconds; inductor caches it
    on disk for the next run). Feed-forward policies only: `validate_compile`."""

    def loss(mb: TensorDictBase) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        return minibatch_loss(loss_module, ac, mb, normalize)

    return torch.compile(loss, dynamic=False)


def update_loss_fn(
    loss_module: ClipPPOLoss, ac: ActorCritic, algo: DictConfig, compile_update: bool = False
) -> Callable[[TensorDictBase], tuple[torch.Tensor, dict[str, torch.Tensor]]]:
    """The minibatch loss the update runs (`ppo.train`, and bench's compute limit times the
    same): `minibatch_loss`, through `compiled_minibatch_loss` with `compile_update` for a
    feed-forward policy."""
    normalize = algo.advantage_norm == "minibatch"
    if compile_update and not ac.state_keys:
        return compiled_minibatch_loss(loss_module, ac, normalize)
    return functools.partial(minibatch_loss, loss_module, ac, normalize=normalize)


def validate_compile(cfg: DictConfig) -> None:
    """`train.compile`: true or false; true needs a feed-forward policy and a C++ compiler
    (inductor's CPU backend builds its kernels with one)."""
    import shutil

    value = OmegaConf.select(cfg, "train.compile", default=False)
    if not isinstance(value, bool):
        raise ConfigError(f"train.compile={value!r}: must be true or false")
    if not value:
        return
    memory = OmegaConf.select(cfg, "policy.memory", default="none")
    if memory not in (None, "none"):
        raise ConfigError(
            f"train.compile=true: feed-forward policies only (policy.memory={memory}); "
            "set train.compile=false"
        )
    from torch._inductor import config as inductor_config

    cxx = inductor_config.cpp.cxx
    names = [str(c) for c in (cxx if isinstance(cxx, tuple | list) else (cxx,)) if c] or ["g++"]
    if not any(shutil.which(c) for c in names):
        raise ConfigError(
            "train.compile=true: torch.compile's CPU backend needs a C++ compiler "
            f"({' or '.join(map(str, names))}) and none is on PATH; install one "
            "(apt-get install g++) or set train.compile=false"
        )


def make_optimizer(params, algo: DictConfig) -> torch.optim.Optimizer:
    """Adam; the fused kernel beats foreach on CPU for these model sizes."""
    return torch.optim.Adam(params, lr=float(algo.lr.start), eps=float(algo.adam_eps), fused=True)


def learning_rate(algo: DictConfig, progress: float) -> float:
    """lr at `progress` in [0, 1] of training: {kind: constant|linear, start, end}."""
    lr = algo.lr
    if lr.kind == "constant":
        return float(lr.start)
    if lr.kind == "linear":
        return float(lr.start + (lr.get("end", 0.0) - lr.start) * progress)
    raise ConfigError(f"algo.lr.kind={lr.kind!r}: must be one of {', '.join(LR_SCHEDULES)}")


@torch.no_grad()
def add_advantages(batch: TensorDictBase, ac: ActorCritic, gamma: float, lmbda: float) -> None:
    """GAE (Schulman et al. 2016) on a [B, T] batch, reusing the values the rollout recorded.

    V(s_{t+1}) is V at t+1 of the same rollout, except at the last step and where an episode
    was truncated (its final frame lives only in `next`); only those few frames are encoded.
    """
    value = batch["state_value"]
    next_value = torch.empty_like(value)
    next_value[:, :-1] = value[:, 1:]
    done = batch["next", "done"]
    terminated = batch["next", "terminated"]
    need = (done & ~terminated).squeeze(-1)
    need[:, -1] = True
    if need.any():
        nxt = batch["next"][need].select(*ac.encoder.in_keys)
        next_value[need] = ac.critic(ac.encoder(nxt))["state_value"]
    adv, target = generalized_advantage_estimate(
        gamma, lmbda, value, next_value, batch["next", "reward"], done, terminated, time_dim=-2
    )
    batch["advantage"] = adv
    batch["value_target"] = target


class _DeferredInterrupt:
    """Ctrl-C during an update is acted on at the next update boundary, so the checkpoint it
    writes is exact; a second Ctrl-C interrupts at once."""

    def __init__(self) -> None:
        self.requested = False
        self._old: Any = None

    def __enter__(self) -> _DeferredInterrupt:
        try:
            self._old = signal.signal(signal.SIGINT, self._handle)
        except ValueError:  # not the main thread: leave SIGINT alone
            self._old = None
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        log.warning(
            "interrupt: finishing this update, then saving a checkpoint (Ctrl-C again to abort)"
        )

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)


def make_collector(
    env: EnvBase,
    policy: Any,
    frames_per_batch: int,
    memory: bool,
    device: torch.device | None = None,
) -> Collector | PipelinedCollector:
    """PPO's collector on `env`: double-buffered over a pool built for it (algos/pipeline.py),
    otherwise TorchRL's, lock-step."""
    if can_pipeline(env, memory=memory):
        return PipelinedCollector(env, policy, frames_per_batch, device=device)
    # total_frames=-1: the loop stops itself, because the collector closes the env before
    # yielding its last batch, and the final checkpoint needs the envs' state.
    # The fused rollout module, trust_policy, no trajectory ids and no preallocated buffers:
    # each cut measurable per-step overhead on 2 cores (bench ppo).
    return Collector(
        env,
        policy,
        frames_per_batch=frames_per_batch,
        total_frames=-1,
        auto_register_policy_transforms=False,
        trust_policy=True,
        track_traj_ids=False,
        use_buffers=False,
        **(
            {"env_device": env.device, "policy_device": device, "storing_device": device}
            if device is not None and device.type != "cpu"
            else {}
        ),
    )


def train(
    env: EnvBase,
    ac: ActorCritic,
    algo: DictConfig,
    total_frames: int,
    logger: MetricLogger,
    state: PPOState,
    optimizer: torch.optim.Optimizer,
    checkpoint: Callable[[PPOState], None],
    checkpoint_every: int,
    on_update: Callable[[PPOState, dict], None] | None = None,
    rng: dict | None = None,
    device: torch.device | None = None,
    compile_update: bool = False,
) -> dict[str, float]:
    """Run PPO from `state` until `total_frames`; returns the final train metrics.

    `compile_update` runs each minibatch's loss through `compiled_minibatch_loss`.

    `rng` (from a checkpoint) is restored once the collector exists, so a resumed run draws
    the same actions and minibatches as the uninterrupted one. With a non-CPU `device` (where
    `ac` already is), the collector moves each step's observations there for the policy and
    keeps the rollout there for the update; the envs stay on the CPU.
    """
    frames_per_batch = env.batch_size.numel() * algo.rollout_steps
    remaining = total_frames - state.frames
    if remaining <= 0:
        return summarise(state, {})
    n_updates_total = math.ceil(total_frames / frames_per_batch)
    loss_module = make_loss(ac, algo)
    update_loss = update_loss_fn(loss_module, ac, algo, compile_update)
    params = [p for p in ac.parameters() if p.requires_grad]
    carry = memory_carry_of(env) if ac.state_keys else None
    if carry is not None:
        carry.load(state.memory_carry)  # a resumed run continues its episodes' memories

    def new_collector() -> Collector | PipelinedCollector:
        return make_collector(env, ac.rollout, frames_per_batch, bool(ac.state_keys), device)

    collector = new_collector()
    if rng is not None:
        set_rng_state(rng)
    ac.rollout_mode()
    # With env worker processes, the state at the start of each rollout is kept, so that a
    # worker that dies (SIGKILL, the OOM killer) costs one redone rollout, not the run: the
    # pool restarts, the envs and RNG go back to that state, and the same rollout is
    # collected again (the run stays equal to an uninterrupted one).
    pool = getattr(env, "base_env", env)
    restartable = hasattr(pool, "restart")
    snapshot = (env.get_state(), rng_state(), state.memory_carry) if restartable else None
    last: dict[str, float] = {}
    t_collect = time.perf_counter()
    with _DeferredInterrupt() as interrupt:
        batches = iter(collector)
        while True:
            try:
                batch = next(batches)
            except WorkerDied as e:
                if snapshot is None:
                    raise
                state.worker_restarts += 1
                log.warning(
                    "%s; restarting the env workers and redoing the rollout of update %d "
                    "(restart %d of this run)",
                    e,
                    state.update + 1,
                    state.worker_restarts,
                )
                collector.shutdown(close_env=False, raise_on_error=False)  # keeps the env
                pool.restart()
                env.load_state(snapshot[0])
                if carry is not None:
                    carry.load(snapshot[2])
                collector = new_collector()
                set_rng_state(snapshot[1])
                batches = iter(collector)
                continue
            # rollout
            t_update = time.perf_counter()
            collect_s = t_update - t_collect
            batch = batch.reshape(-1, batch.shape[-1])  # [workers, envs, T] -> [B, T]
            done = batch["next", "done"].squeeze(-1)
            for row in (
                batch["next"][done]
                .select(*[k for k in batch["next"].keys() if str(k).startswith("episode_")])
                .unbind(0)
            ):
                state.episodes.append({k[len("episode_") :]: float(v) for k, v in row.items()})

            if ac.state_keys:
                state.memory_carry = _memory_carry(batch, ac.state_keys)

            # advantages
            add_advantages(batch, ac, algo.gamma, algo.gae_lambda)

            # update
            ac.update_mode()
            lr = learning_rate(algo, state.update / max(n_updates_total, 1))
            for group in optimizer.param_groups:
                group["lr"] = lr
            keys = (
                (*_MINIBATCH_KEYS, "is_init", *ac.state_keys) if ac.state_keys else _MINIBATCH_KEYS
            )
            flat = batch.select(*[k for k in keys if k in batch.keys()])
            # Memory policies train on whole [envs, T] segments (rows), others on frames.
            flat = flat if ac.state_keys else flat.reshape(-1)
            per_minibatch = (
                algo.minibatch_size // batch.shape[-1] if ac.state_keys else algo.minibatch_size
            )
            if algo.advantage_norm == "batch":
                flat["advantage"] = normalize_advantage(flat["advantage"])
            stats: dict[str, list[float]] = {
                "policy": [],
                "value": [],
                "entropy": [],
                "kl": [],
                "clip": [],
            }
            for epoch in range(algo.epochs):
                for i, idx in enumerate(torch.randperm(flat.shape[0]).split(per_minibatch)):
                    with set_recurrent_mode(bool(ac.state_keys)):
                        loss, terms = update_loss(flat[idx])
                    optimizer_step(
                        optimizer,
                        loss,
                        params,
                        f"update {state.update + 1}, epoch {epoch + 1}, minibatch {i + 1}",
                        {k: terms[k] for k in ("policy", "value", "entropy")},
                        algo.max_grad_norm,
                    )
                    for key, value in terms.items():
                        stats[key].append(value.item())

            ac.rollout_mode()

            # bookkeeping
            now = time.perf_counter()
            state.update += 1
            state.frames += batch.numel()
            state.wall_s += now - t_collect
            state.collect_s += collect_s
            state.update_s += now - t_update
            last = summarise(state, stats)
            if restartable:
                last["train/worker_restarts"] = float(state.worker_restarts)
            if ("next", BLIND_KEY) in batch.keys(include_nested=True):  # box observations
                last["train/blindness"] = float(batch["next", BLIND_KEY].float().mean())
            last.update(
                {
                    "train/lr": lr,
                    "time/fps": batch.numel() / (now - t_collect),
                    "time/collect_s": collect_s,
                    "time/update_s": now - t_update,
                }
            )
            logger.log(state.frames, last)
            if on_update is not None:
                on_update(state, last)
            if (
                state.update % checkpoint_every == 0
                or state.frames >= total_frames
                or interrupt.requested
            ):
                checkpoint(state)
            if restartable:
                snapshot = (env.get_state(), rng_state(), state.memory_carry)
            if interrupt.requested:
                collector.shutdown()
                raise KeyboardInterrupt
            t_collect = time.perf_counter()
            state.wall_s += t_collect - now  # logging and checkpoints: the time split's "other"
            if state.frames >= total_frames:
                break
    collector.shutdown()
    return last


def _memory_carry(batch: TensorDictBase, keys: tuple[str, ...]) -> dict[str, torch.Tensor]:
    """What the collector carries into the next rollout: `is_init` where the last step ended
    an episode (the env was reset), and the recurrent state, zero there."""
    done = batch["next", "done"][:, -1].clone()
    out = {"is_init": done}
    for key in keys:
        nxt = batch["next", key][:, -1]
        out[key] = torch.where(done.reshape(-1, *[1] * (nxt.dim() - 1)), 0.0, nxt).clone()
    return out


def summarise(state: PPOState, stats: dict[str, list[float]]) -> dict[str, float]:
    """Train metrics: episode measures over the last 100 episodes, losses over the update."""
    out: dict[str, float] = {}
    if state.episodes:
        eps = list(state.episodes)
        for key, name in (
            ("return", "episode_reward"),
            ("success", "success_rate"),
            ("length", "episode_length"),
            ("spl", "spl"),
            ("soft_spl", "soft_spl"),
            ("collisions", "collisions"),
            ("coverage", "coverage"),
        ):
            out[f"train/{name}"] = sum(e[key] for e in eps) / len(eps)
    names = {
        "policy": "loss_policy",
        "value": "loss_value",
        "entropy": "entropy",
        "kl": "approx_kl",
        "clip": "clip_fraction",
    }
    for key, values in stats.items():
        if values:
            out[f"train/{names[key]}"] = sum(values) / len(values)
    return out
