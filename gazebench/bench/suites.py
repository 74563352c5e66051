"""`gazebench bench env|ppo|all`: throughput as ratios against references measured in the same run.

- env: the raw MuJoCo render rate of a scene vs `env.step` (RGB + target mask) over the same
  camera poses, then the batched env with 1 and with all workers, and the machine's ceiling
  for the workers: as many independent processes over one (bench/env_ceiling.py).
- frozen: PPO with a frozen ResNet18 (features computed once per step, cached in the rollout)
  vs the same backbone fine-tuned end to end.
- ppo: gazebench PPO vs Stable-Baselines3 PPO (CnnPolicy) at equal hyperparameters on the same
  env, and the compute limit: env step + policy forward + epochs x (forward + backward), each
  timed alone.
"""

from __future__ import annotations

import functools
import logging
import math
import os
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf, open_dict

from gazebench.envs.factory import (
    double_buffer,
    env_kwargs,
    make_single_env,
    make_vector_env,
    reward_config,
    validate_env_config,
)
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import (
    composed_node,
    group_options,
    write_json_atomic,
    write_summary,
)
from gazebench.runtime.machine import machine_line
from gazebench.runtime.paths import CONF_DIR
from gazebench.runtime.validate import require_choice, require_int, require_number

log = logging.getLogger(__name__)
SUITES = ("env", "ppo", "gaze", "frozen", "data", "all")
# conf/policy is shared with eval (the policy it plays); bench times PPO's actor-critic only.
GROUP_CHOICES = {"policy": ("actor_critic",)}


# the SB3 contender's vec env: seed 000's (DummyVecEnv), and one process an env
SB3_VEC_ENVS = ("dummy", "subproc")


def validate(cfg: DictConfig) -> None:
    require_choice(cfg, "suite", SUITES)
    validate_env_config(cfg.env)
    require_number(cfg, "bench.seconds", low=0.0, low_inclusive=False)
    require_int(cfg, "bench.repeats", minimum=1)
    require_int(cfg, "bench.frames", minimum=1)
    require_int(cfg, "bench.train_frames", minimum=1)
    require_int(cfg, "bench.workers", minimum=1)
    require_choice(cfg, "bench.sb3_vec_env", SB3_VEC_ENVS)
    from gazebench.gaze.data.atari_synth import synth_games

    require_choice(cfg, "bench.data.game", synth_games())
    require_int(cfg, "bench.data.frames", minimum=1)
    require_int(cfg, "bench.data.threads", minimum=1)
    from gazebench.models.bc_policy import MIN_RESOLUTION

    for key in ("batch_size", "frames", "threads"):
        require_int(cfg, f"bench.data.tagil.{key}", minimum=1)
    require_int(cfg, "bench.data.tagil.resolution", minimum=MIN_RESOLUTION)  # the policy's convs
    nets = group_options(CONF_DIR, "imitation")
    for name in cfg.bench.data.tagil_policies:
        if name not in nets:
            raise ConfigError(
                f"bench.data.tagil_policies: {name!r} is not an imitation net; "
                f"choose from {', '.join(nets)}"
            )
    from gazebench.algos.ppo import validate_algo
    from gazebench.models.factory import validate_fusion

    validate_algo(cfg)
    validate_fusion(cfg)  # fusion keys, the backbone and what the fusion needs of it
    if cfg.suite in ("ppo", "all") and int(cfg.env.resolution) < 36:
        raise ConfigError(
            f"env.resolution={cfg.env.resolution}: bench ppo needs >= 36 (Stable-Baselines3's NatureCNN has no padding)"
        )


def _say(line: str) -> None:
    print(line, flush=True)


def _rate(fn: Callable[[], int], seconds: float) -> float:
    """Items per second of `fn` (which returns how many items it did) over ~`seconds`."""
    done, start = 0, time.perf_counter()
    while True:
        done += fn()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return done / elapsed


# -- env ------------------------------------------------------------------------------------------
def bench_env(cfg: DictConfig) -> dict[str, float]:
    from gazebench.envs.kitchen import speed_report

    env = make_single_env(env_kwargs(cfg.env), reward_config(cfg.reward))
    env.reset(seed=int(cfg.seed))
    # env.step, then the raw render of the very poses those steps visited, in alternating
    # chunks, so load drift hits both alike; repeated, median taken.
    n = max(50, int(float(cfg.bench.seconds) * 1000))
    reports = [
        speed_report(env, n=n, seed=int(cfg.seed) + i) for i in range(int(cfg.bench.repeats))
    ]
    env.close()
    raw_fps = statistics.median(r["raw_fps"] for r in reports)
    step_fps = statistics.median(r["step_fps"] for r in reports)
    ratio = statistics.median(r["ratio"] for r in reports)
    res = int(cfg.env.resolution)
    _say(
        f"env: scene {res}x{res}, fov {cfg.env.fov_deg}, complexity {cfg.env.complexity}, random train layouts"
    )
    _say(f"env: raw MuJoCo render (RGB)                {raw_fps:8.0f} frames/s")
    _say(f"env: env.step (RGB + target mask), 1 env    {step_fps:8.0f} steps/s")
    # In this process, all workers lock-step, all workers double-buffered: each collecting
    # rollouts with a uniform-random policy through the collector that training uses for it,
    # interleaved `repeats` times so load drift hits all alike; medians.
    workers = int(cfg.bench.workers)
    # (stepping processes, double-buffered, env.main_envs): lock-step by default lets this
    # process step a share beside workers - 1 worker processes; "workers only" is the layout
    # of `workers` worker processes with this process waiting (env.main_envs=0).
    modes = {
        "1 worker": (1, False, "auto"),
        "lock-step": (workers, False, "auto"),
        "workers only": (workers, False, 0),
        "double-buffered": (workers, True, "auto"),
    }
    if workers == 1:
        del modes["lock-step"], modes["workers only"]
    # one number of envs for every layout: a multiple of 2 per worker (double buffering)
    n_envs = 2 * workers * max(1, int(cfg.env.num_envs) // (2 * workers))
    rates: dict[str, list[float]] = {m: [] for m in modes}
    for _ in range(int(cfg.bench.repeats)):
        for mode, (w, db, main) in modes.items():
            rates[mode].append(_vector_rate(cfg, n_envs, w, db, float(cfg.bench.seconds), main))
    batch = {m: statistics.median(r) for m, r in rates.items()}
    for mode, (w, _, _) in modes.items():
        _say(
            f"env: {n_envs} envs, {w} worker(s), {mode:<15} "
            f"{batch[mode]:8.0f} steps/s (range {min(rates[mode]):.0f}-{max(rates[mode]):.0f})"
        )
    lock = batch.get("lock-step", batch["1 worker"])
    scaling, buffered = lock / batch["1 worker"], batch["double-buffered"] / batch["1 worker"]
    apart = batch.get("workers only", batch["1 worker"]) / batch["1 worker"]
    ceiling = _workers_ceiling(cfg, n_envs, workers)
    _say(f"env_step_vs_raw_render={ratio:.3f}")
    _say(f"env: all workers ({workers}) over 1 worker, same envs; lock-step, double-buffered:")
    _say(f"env_workers_scaling={scaling:.3f}")
    _say(f"env_workers_scaling_workers_only={apart:.3f}")
    _say(f"env_workers_scaling_double_buffer={buffered:.3f}")
    _say(f"env: the machine's ceiling, {workers} independent processes over 1 (raw calls):")
    _say(f"env_workers_ceiling={ceiling:.3f}")
    return {
        "bench/env_workers_ceiling": ceiling,
        "bench/raw_render_fps": raw_fps,
        "bench/env_step_fps": step_fps,
        "bench/env_step_vs_raw_render": ratio,
        "bench/env_workers_scaling": scaling,
        "bench/env_workers_scaling_double_buffer": buffered,
        "bench/env_workers_scaling_workers_only": apart,
        **{
            f"bench/batched_env_fps_{m.replace(' ', '_').replace('-', '_')}": v
            for m, v in batch.items()
        },
    }


def _workers_ceiling(cfg: DictConfig, n_envs: int, workers: int) -> float:
    """`workers` independent processes each stepping n_envs / workers envs alone, over the
    n_envs in this process, through the same raw calls (gazebench/bench/env_ceiling.py);
    interleaved `repeats` times, medians."""

    from gazebench.bench.env_ceiling import independent_rate, raw_rate
    from gazebench.envs.vector import InProcessVectorEnv

    kwargs, reward = env_kwargs(cfg.env), reward_config(cfg.reward)
    fns = [functools.partial(make_single_env, kwargs, reward) for _ in range(n_envs)]
    seconds, seed = float(cfg.bench.seconds), int(cfg.seed)
    alone: list[float] = []
    apart: list[float] = []
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as each of the independent processes
    try:
        for _ in range(int(cfg.bench.repeats)):
            env = InProcessVectorEnv(fns)
            alone.append(raw_rate(env, seconds, seed))
            env.close(raise_if_closed=False)
            apart.append(independent_rate(fns, workers, seconds, seed))
    finally:
        torch.set_num_threads(threads)
    one, many = statistics.median(alone), statistics.median(apart)
    _say(
        f"env: raw calls, {n_envs} envs in 1 process      {one:8.0f} steps/s "
        f"(range {min(alone):.0f}-{max(alone):.0f})"
    )
    _say(
        f"env: raw calls, {workers} independent processes {many:8.0f} steps/s "
        f"(range {min(apart):.0f}-{max(apart):.0f})"
    )
    return many / one


class _UniformPolicy(torch.nn.Module):
    """A rollout module's outputs (action, its log-prob, a value) for uniform-random actions."""

    def __init__(self, n_actions: int):
        super().__init__()
        self.n = n_actions

    def forward(self, pixels: torch.Tensor):
        action = torch.randint(0, self.n, pixels.shape[:1])
        logp = torch.full(action.shape, -math.log(self.n))
        return action, logp, torch.zeros(action.shape[0], 1)


def _vector_rate(
    cfg: DictConfig,
    num_envs: int,
    workers: int,
    double_buffer: bool,
    seconds: float,
    main_envs: int | str = "auto",
) -> float:
    """Env steps/s of rollout collection (num_envs x algo.rollout_steps a batch) with a
    uniform-random policy, through the collector PPO would use for this layout."""
    from tensordict.nn import TensorDictModule

    from gazebench.algos.ppo import make_collector

    with open_dict(cfg):
        env_cfg = cfg.env.copy()
        env_cfg.workers = workers
        env_cfg.double_buffer = double_buffer
        env_cfg.num_envs = num_envs
        env_cfg.main_envs = main_envs
    env = make_vector_env(env_cfg, cfg.reward, seed=int(cfg.seed))
    policy = TensorDictModule(
        _UniformPolicy(int(env.action_spec.space.n)),
        in_keys=["pixels"],
        out_keys=["action", "action_log_prob", "state_value"],
    )
    frames = env.batch_size.numel() * int(cfg.algo.rollout_steps)
    collector = make_collector(env, policy, frames, memory=False)
    batches = iter(collector)
    next(batches)  # the workers' start-up and the first reset
    rate = _rate(lambda: next(batches).numel(), seconds)
    collector.shutdown()
    return rate


# -- ppo ------------------------------------------------------------------------------------------
def ppo_fps(cfg: DictConfig, frames: int, log_dir: Path) -> float:
    """gazebench PPO training frames/s (env, gaze source, rollout, GAE, updates) in the steady
    state: timed after a warm-up update on the same env and model, which pays for oneDNN
    primitive creation, the allocator, the collector's start and the env workers' first steps,
    as the first of a real run's hundreds of updates does."""
    return train_once(cfg, frames, log_dir, warmup_updates=1)


def train_once(
    cfg: DictConfig,
    frames: int,
    log_dir: Path,
    device: torch.device | None = None,
    around: Callable[[], Any] | None = None,
    warmup_updates: int = 0,
) -> float:
    """Frames/s of `ppo.train` on a fresh env and actor-critic of `cfg` (on `device`) over
    `frames`, after `warmup_updates` untimed updates of the same run (timed from the first
    rollout when 0); `around()` gives a context manager to run the whole run in
    (bench/gpu_share.py's profiler)."""
    import contextlib

    from gazebench.algos import ppo
    from gazebench.algos.ppo_env import make_ppo_env
    from gazebench.models.factory import make_actor_critic, make_frozen_features
    from gazebench.runtime.metrics_log import MetricLogger

    torch.manual_seed(int(cfg.seed))
    frozen = make_frozen_features(cfg, device=device)
    env = make_ppo_env(cfg, seed=int(cfg.seed), device=device or "cpu", frozen=frozen)
    ac = make_actor_critic(cfg, int(env.action_spec.space.n), device=device, frozen=frozen)
    opt = ppo.make_optimizer(ac.parameters(), cfg.algo)
    warmup_frames = warmup_updates * int(env.batch_size.numel()) * int(cfg.algo.rollout_steps)
    marks: dict[str, float] = {}

    def synchronize() -> None:
        if device is not None and device.type == "cuda":
            torch.cuda.synchronize(device)

    def on_update(state: ppo.PPOState, _metrics: dict) -> None:
        # The clock runs from the end of the warm-up update to the end of the last update: a
        # run's collector shutdown (joining env workers: about 1 s with 2) is its end, not its
        # rate, as SB3's clock ends when `learn` returns and before its envs close.
        synchronize()
        marks["frames"] = state.frames - warmup_frames  # the last update may pass `frames`
        marks["end"] = time.perf_counter()
        if state.frames == warmup_frames:
            marks["start"] = marks["end"]

    # The first reset opens every env's GL context: a run's start-up, which its summary.json
    # fps leaves out too (train_vs_bench); the SB3 contender pays it before its clock as well.
    env.reset()
    with MetricLogger(log_dir, tensorboard=False) as logger:
        with around() if around is not None else contextlib.nullcontext():
            marks["start"] = time.perf_counter()
            ppo.train(
                env,
                ac,
                cfg.algo,
                warmup_frames + frames,
                logger,
                ppo.PPOState(),
                opt,
                lambda s: None,
                10**9,
                on_update=on_update,
                device=device,
                compile_update=bool(cfg.train.get("compile", False)),
            )
    env.close()
    return marks["frames"] / (marks["end"] - marks["start"])


def bench_gaze(cfg: DictConfig, run_dir: Path) -> dict[str, float]:
    """Training frames/s with fusion=weighted gaze=learned vs fusion=none, same run."""
    from gazebench.gaze.models import to_checkpoint
    from gazebench.gaze.provider import resolve_gaze_checkpoint
    from gazebench.tasks.train_gaze import default_image_model

    frames = max(int(cfg.bench.frames), int(cfg.env.num_envs) * int(cfg.algo.rollout_steps))
    res = int(cfg.env.resolution)
    gaze_pt, note = None, ""
    try:
        found = resolve_gaze_checkpoint(
            cfg.bench.gaze_checkpoint, "bench.gaze_checkpoint", runs_dir=str(cfg.paths.runs_dir)
        )
        kwargs = torch.load(found, map_location="cpu", weights_only=True).get("kwargs", {})
        if int(kwargs.get("out_resolution") or kwargs.get("resolution", -1)) == res:
            gaze_pt, note = str(found), str(found)
        elif cfg.bench.gaze_checkpoint not in (None, "auto"):
            raise ConfigError(
                f"bench.gaze_checkpoint={found}: its heatmaps do not match env.resolution={res}"
            )
    except ConfigError:
        if cfg.bench.gaze_checkpoint not in (None, "auto"):
            raise
    if gaze_pt is None:
        # Speed does not depend on the weights: time the default train-gaze model, freshly
        # initialised.
        model = default_image_model(res)
        gaze_pt = str(run_dir / f"{model.model_name}_random_init.pt")
        torch.save(to_checkpoint(model), gaze_pt)
        note = (
            f"the default train-gaze model ({model.model_name} {model.init_kwargs}), random init "
            f"(no {res}x{res} train-gaze run found; timing only)"
        )
    configs = {}
    for name, fusion, gaze in (
        ("none", "none", {"source": "none"}),
        ("weighted", "weighted", {"source": "learned", "checkpoint": gaze_pt}),
    ):
        with open_dict(cfg):
            v = cfg.copy()
            v.fusion = composed_node("bench", "fusion", [f"fusion={fusion}"])
            v.gaze = OmegaConf.create(gaze)
        configs[name] = v
    variants = _interleaved_ppo(
        cfg,
        configs,
        frames,
        run_dir / "gaze",
        {"none": "fusion=none", "weighted": "fusion=weighted gaze=learned"},
        prefix="gaze: PPO ",
        note=f"gaze: learned gaze model: {note}",
    )
    ratio = variants["weighted"] / variants["none"]
    _say(f"gaze_fps_vs_none={ratio:.3f}")
    return {
        "bench/ppo_fps_fusion_none": variants["none"],
        "bench/ppo_fps_weighted_learned": variants["weighted"],
        "bench/gaze_fps_vs_none": ratio,
    }


def _interleaved_ppo(
    cfg: DictConfig,
    configs: dict[str, DictConfig],
    frames: int,
    log_dir: Path,
    labels: dict[str, str],
    prefix: str,
    note: str | None = None,
) -> dict[str, float]:
    """PPO training frames/s of each config, `bench.repeats` interleaved rounds, medians.

    Interleaving matters: the VM's speed drifts by up to 2x over minutes, and timing one
    contender after the other would put that drift into their ratio. Prints a line each."""
    runs: dict[str, list[float]] = {name: [] for name in configs}
    for _ in range(max(1, int(cfg.bench.repeats))):
        for name, v in configs.items():
            runs[name].append(ppo_fps(v, frames, Path(f"{log_dir}_{name}")))
    medians = {name: statistics.median(rates) for name, rates in runs.items()}
    if note:
        _say(note)
    width = max(len(label) for label in labels.values()) + 1
    for name, label in labels.items():
        r = runs[name]
        _say(
            f"{prefix}{label:{width}s}{medians[name]:8.1f} frames/s "
            f"(median of {len(r)}: {min(r):.1f}-{max(r):.1f})"
        )
    return medians


def bench_frozen(cfg: DictConfig, run_dir: Path) -> dict[str, float]:
    """Training frames/s with `backbone=resnet18 backbone.frozen=true` (Peek-a-bot: the heads
    train on features the env computes once per step) vs the same backbone fine-tuned end to
    end, interleaved `bench.repeats` times, same run."""
    frames = max(int(cfg.bench.frames), int(cfg.env.num_envs) * int(cfg.algo.rollout_steps))
    configs = {}
    for name, frozen in (("finetune", False), ("frozen", True)):
        with open_dict(cfg):
            v = cfg.copy()
            v.backbone = composed_node(
                "bench", "backbone", ["backbone=resnet18", f"backbone.frozen={frozen}"]
            )
            v.fusion = composed_node("bench", "fusion", ["fusion=none"])
            v.gaze = OmegaConf.create({"source": "none"})
        configs[name] = v
    res = int(cfg.env.resolution)
    fps = _interleaved_ppo(
        cfg,
        configs,
        frames,
        run_dir / "frozen",
        {"finetune": "fine-tuned end to end", "frozen": "frozen, features cached"},
        prefix=f"frozen: PPO, ResNet18 at {res}x{res}, ",
    )
    ratio = fps["frozen"] / fps["finetune"]
    _say(f"frozen_fps_vs_finetune={ratio:.3f}")
    return {
        "bench/ppo_fps_resnet18_finetune": fps["finetune"],
        "bench/ppo_fps_resnet18_frozen": fps["frozen"],
        "bench/frozen_fps_vs_finetune": ratio,
    }


def bench_data(cfg: DictConfig, run_dir: Path) -> dict[str, float]:
    """Atari-HEAD preprocessing (flow + saliency + gaze maps) cold and cached; train-tagil speed."""
    from gazebench.algos.bc import bench_tagil
    from gazebench.gaze.data.atari_cache import bench_preprocess

    d = cfg.bench.data
    r = bench_preprocess(
        n_frames=int(d.frames),
        game=str(d.game),
        threads=int(d.threads),
        seed=int(cfg.seed),
        repeats=int(cfg.bench.repeats),
        workdir=str(run_dir),
    )
    _say(
        f"data: {int(d.frames)} synthetic {d.game} frames, {int(d.threads)} threads, best of {cfg.bench.repeats}"
    )
    _say(f"data: Farneback flow alone, 1 thread        {r['flow_only_fps']:8.0f} frames/s")
    _say(
        f"data: parallel capacity of {int(d.threads)} threads       {r['parallel_capacity']:8.2f}x"
    )
    _say(
        f"data: preprocessing, cold (median)          {r['preprocess_cold_fps_median']:8.0f} frames/s"
    )
    out = {f"bench/{k}": float(v) for k, v in r.items() if isinstance(v, int | float)}
    for policy in d.tagil_policies:
        params = {
            **OmegaConf.to_container(d.tagil, resolve=True),
            "policy": policy,
            "seconds": float(cfg.bench.seconds),
        }
        sps = bench_tagil(params)
        _say(f"data: train-tagil policy={policy:<6} (CPU)      {sps:8.1f} samples/s")
        out[f"bench/tagil_{policy}_samples_per_s"] = sps
    _say(f"preprocess_cold_fps={r['preprocess_cold_fps']:.1f}")
    _say(f"cache_speedup={r['cache_speedup']:.1f}")
    return out


def bench_ppo(cfg: DictConfig, run_dir: Path) -> dict[str, float]:
    algo, frames = cfg.algo, int(cfg.bench.frames)
    n_envs = int(cfg.env.num_envs)
    frames_per_update = n_envs * int(algo.rollout_steps)
    frames = max(frames, frames_per_update)
    _say(
        f"ppo: {n_envs} envs x {algo.rollout_steps} steps, minibatch {algo.minibatch_size}, {algo.epochs} epochs, "
        f"{cfg.env.resolution}x{cfg.env.resolution}, {frames} frames each after one warm-up update of the same run"
    )

    # The two contenders interleaved, bench.repeats rounds, medians with their ranges: the VM's
    # speed drifts over minutes, and one after the other would put the drift into the ratio.
    # A third contender where the pool can double-buffer: the same work over bench.workers
    # env workers, rendering one half of the envs while the policy runs on the other.
    buffered = _double_buffered(cfg)
    runs: dict[str, list[float]] = {"ours": [], "sb3": [], **({"db": []} if buffered else {})}
    for i in range(max(1, int(cfg.bench.repeats))):
        runs["ours"].append(ppo_fps(cfg, frames, run_dir / f"gazebench_ppo_{i}"))
        runs["sb3"].append(_sb3_fps(cfg, frames))
        if buffered is not None:
            runs["db"].append(ppo_fps(buffered, frames, run_dir / f"gazebench_ppo_db_{i}"))
    ours, sb3 = (statistics.median(runs[k]) for k in ("ours", "sb3"))
    vec = str(cfg.bench.sb3_vec_env)

    def rng(key: str) -> str:
        r = runs[key]
        return f"(median of {len(r)}: {min(r):.1f}-{max(r):.1f})"

    _say(
        f"ppo: gazebench PPO (TorchRL), {cfg.env.workers} worker(s) {ours:8.1f} frames/s {rng('ours')}"
    )
    db = statistics.median(runs["db"]) if buffered is not None else None
    if buffered is not None:
        _say(
            f"ppo: gazebench PPO, {buffered.env.workers} workers double-buffered "
            f"{db:8.1f} frames/s {rng('db')}"
        )
    _say(f"ppo: Stable-Baselines3 PPO (CnnPolicy, {vec} vec env) {sb3:8.1f} frames/s {rng('sb3')}")
    serial, parallel, parts = _compute_limit(cfg)
    workers = int(cfg.env.workers)
    _say(
        f"ppo: per frame: env step {parts['env_ms']:.3f} ms, policy forward (the rollout's "
        f"fused path) {parts['forward_ms']:.3f} ms, train step {parts['train_ms']:.3f} ms"
    )
    _say(
        f"ppo: compute limit, serial   {serial:8.1f} frames/s = 1 / (env + forward + "
        f"{algo.epochs} x train)"
    )
    _say(
        f"ppo: compute limit, parallel {parallel:8.1f} frames/s = 1 / (max(env / {workers} "
        f"workers, forward) + {algo.epochs} x train)"
    )
    train_fps = _train_run_fps(cfg, run_dir / "train_ppo_run")
    _say(f"ppo: gazebench train-ppo, same config   {train_fps:8.1f} frames/s (its summary.json)")
    # Against SB3's SubprocVecEnv the ratios carry its name (issue 10: ppo_fps_vs_sb3_subproc);
    # plain ppo_fps_vs_sb3 is against DummyVecEnv, SB3's default and seed 000's setting.
    vs = "vs_sb3" if vec == "dummy" else f"vs_sb3_{vec}"
    _say(f"ppo_fps_{vs}={ours / sb3:.3f}")
    if db is not None:
        _say(f"ppo_fps_{vs}_double_buffer={db / sb3:.3f}")
    _say(f"ppo_limit_{vs}={parallel / sb3:.3f}")
    _say(f"ppo_fraction_of_compute_limit={ours / parallel:.3f}")
    _say(f"train_vs_bench={train_fps / ours:.3f}")
    return {
        "bench/train_ppo_fps": train_fps,
        "bench/train_vs_bench": train_fps / ours,
        "bench/gazebench_ppo_fps": ours,
        "bench/gazebench_ppo_fps_runs": runs["ours"],
        "bench/sb3_ppo_fps": sb3,
        "bench/sb3_ppo_fps_runs": runs["sb3"],
        **(
            {
                "bench/gazebench_ppo_fps_double_buffer": db,
                "bench/gazebench_ppo_fps_double_buffer_runs": runs["db"],
                f"bench/ppo_fps_{vs}_double_buffer": db / sb3,
            }
            if db is not None
            else {}
        ),
        f"bench/ppo_fps_{vs}": ours / sb3,
        "bench/compute_limit_fps": parallel,
        "bench/compute_limit_serial_fps": serial,
        f"bench/ppo_limit_{vs}": parallel / sb3,
        "bench/ppo_fraction_of_compute_limit": ours / parallel,
        **{f"bench/limit_{k}": v for k, v in parts.items()},
    }


def _double_buffered(cfg: DictConfig) -> DictConfig | None:
    """`cfg` over bench.workers double-buffered env workers, or None where that layout is the
    config's own or cannot double-buffer (an odd number of envs a worker, a memory policy)."""
    workers, n = int(cfg.bench.workers), int(cfg.env.num_envs)
    memory = str(OmegaConf.select(cfg, "policy.memory", default="none") or "none") != "none"
    if int(cfg.env.workers) == workers and bool(cfg.env.get("double_buffer", False)):
        return None
    with open_dict(cfg):
        out = cfg.copy()
        out.env.workers, out.env.double_buffer = workers, True
    if memory or n % workers or not double_buffer(out.env, n, workers):
        return None
    return out


def _train_run_fps(cfg: DictConfig, out_dir: Path) -> float:
    """frames/s that a real `gazebench train-ppo` run of this config records in summary.json
    (checkpoints, metrics.jsonl and TensorBoard included), so the bench predicts a run's cost."""
    import json

    from gazebench.tasks import train_ppo

    with open_dict(cfg):
        v = cfg.copy()
        v.task_name = "train-ppo"
        v.resume = None
        v.paths.output_dir = str(out_dir)
        v.train.total_frames = max(int(cfg.bench.train_frames), int(cfg.bench.frames))
        v.train.progress = False
    train_ppo.run(v)
    return float(json.loads((out_dir / "summary.json").read_text())["fps"])


def sb3_learning_rate(
    algo: DictConfig, total_frames: int, frames_per_update: int
) -> float | Callable[[float], float]:
    """`cfg.algo.lr` as SB3's `learning_rate`: the number, or for a linear schedule a function
    of SB3's progress_remaining that gives each update the lr gazebench gives it.

    SB3 calls the schedule before update k (0-based) with progress_remaining = 1 - (k + 1) *
    frames_per_update / total_frames; gazebench's update k runs at progress k / n_updates."""
    from gazebench.algos.ppo import learning_rate

    if algo.lr.kind == "constant":
        return float(algo.lr.start)
    n_updates = max(math.ceil(total_frames / frames_per_update), 1)

    def schedule(progress_remaining: float) -> float:
        k = round((1.0 - progress_remaining) * total_frames / frames_per_update) - 1
        return learning_rate(algo, min(max(k, 0), n_updates) / n_updates)

    return schedule


def sb3_ppo(cfg: DictConfig, vec_env: str = "dummy", total_frames: int | None = None):
    """Stable-Baselines3 PPO (CnnPolicy) on `cfg.env.num_envs` KitchenSearch envs, at the
    hyperparameters of `cfg.algo` (its lr schedule over `total_frames`, by default
    `cfg.train.total_frames`, which `learn` must then be given): the trusted peer of bench ppo
    and of docs/results."""
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv
    except ImportError as e:
        from gazebench.runtime.errors import GazebenchError

        raise GazebenchError(
            "the SB3 peer needs stable-baselines3: pip install -e '.[bench]'"
        ) from e
    algo = cfg.algo
    kwargs = env_kwargs(cfg.env)
    reward = reward_config(cfg.reward)
    vec_cls = SubprocVecEnv if vec_env == "subproc" else DummyVecEnv

    def make():
        return make_single_env(kwargs, reward)

    venv = vec_cls([make for _ in range(int(cfg.env.num_envs))])
    venv.seed(int(cfg.seed))
    return PPO(
        "CnnPolicy",
        venv,
        learning_rate=sb3_learning_rate(
            algo,
            int(cfg.train.total_frames if total_frames is None else total_frames),
            int(cfg.env.num_envs) * int(algo.rollout_steps),
        ),
        n_steps=algo.rollout_steps,
        batch_size=algo.minibatch_size,
        n_epochs=algo.epochs,
        gamma=algo.gamma,
        gae_lambda=algo.gae_lambda,
        clip_range=algo.clip_epsilon,
        ent_coef=algo.entropy_coef,
        vf_coef=algo.value_coef,
        max_grad_norm=algo.max_grad_norm,
        device="cpu",
        seed=int(cfg.seed),
        verbose=0,
    )


def _sb3_fps(cfg: DictConfig, frames: int, warmup_updates: int = 1) -> float:
    """SB3's training frames/s over `frames`, timed as ours (`ppo_fps`): after `warmup_updates`
    updates of the same `learn` call, from the rollout that follows the last of them."""
    from stable_baselines3.common.callbacks import BaseCallback

    class RolloutClock(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.starts: list[float] = []

        def _on_rollout_start(self) -> None:
            self.starts.append(time.perf_counter())

        def _on_step(self) -> bool:
            return True

    warmup = warmup_updates * int(cfg.env.num_envs) * int(cfg.algo.rollout_steps)
    model = sb3_ppo(cfg, str(cfg.bench.sb3_vec_env), warmup + frames)
    model.get_env().reset()  # the envs' GL contexts open outside the clock, as ours
    clock = RolloutClock()
    model.learn(total_timesteps=warmup + frames, callback=clock)
    elapsed = time.perf_counter() - clock.starts[warmup_updates]
    model.get_env().close()
    return (model.num_timesteps - warmup) / elapsed


def minibatch_train_step(ac, cfg: DictConfig, inputs: dict[str, torch.Tensor]) -> Callable[[], int]:
    """One PPO train step as training runs it (the minibatch loss, backward, clip, Adam) on a
    fixed minibatch: the policy's outputs for `inputs` (uint8 pixels, and gaze where the fusion
    reads it) with random advantages and targets. Leaves `ac` in update mode; the step returns
    the minibatch size."""
    from tensordict import TensorDict

    from gazebench.algos import ppo

    algo = cfg.algo
    mb = int(next(iter(inputs.values())).shape[0])
    loss_module = ppo.make_loss(ac, algo)
    opt = ppo.make_optimizer(ac.parameters(), algo)
    params = list(ac.parameters())
    with torch.no_grad():
        sample = ac.policy(TensorDict(dict(inputs), [mb]))
    sample["advantage"] = torch.randn(mb, 1)
    sample["value_target"] = torch.randn(mb, 1)
    sample = sample.exclude("hidden", "logits")
    update_loss = ppo.update_loss_fn(loss_module, ac, algo, bool(cfg.train.get("compile", False)))

    def train_step() -> int:
        loss, _ = update_loss(sample.clone())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, algo.max_grad_norm)
        opt.step()
        return mb

    ac.update_mode()
    return train_step


def _compute_limit(cfg: DictConfig) -> tuple[float, float, dict[str, float]]:
    """(serial limit, parallel limit, per-frame parts): env.step, the policy forward on the
    path training uses (the fused `ac.rollout`), one train step, each timed alone. Serial:
    1 / (env + forward + epochs x train). Parallel, what env workers and pipelining could
    reach: 1 / (max(env / workers, forward) + epochs x train)."""
    from tensordict import TensorDict

    from gazebench.models.factory import make_actor_critic

    seconds = float(cfg.bench.seconds)
    algo = cfg.algo
    env = make_single_env(env_kwargs(cfg.env), reward_config(cfg.reward))
    env.reset(seed=int(cfg.seed))
    rng = np.random.default_rng(0)

    def env_step() -> int:
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        if term or trunc:
            env.reset()
        return 1

    env_fps = _rate(env_step, seconds)
    obs_shape = env.observation_space.shape
    n_actions = int(env.action_space.n)
    env.close()

    ac = make_actor_critic(cfg, n_actions)
    n_envs, mb = int(cfg.env.num_envs), int(algo.minibatch_size)
    step_td = TensorDict(
        {"pixels": torch.randint(0, 256, (n_envs, *obs_shape), dtype=torch.uint8)}, [n_envs]
    )

    ac.rollout_mode()
    fused = set(ac.rollout.in_keys) <= set(step_td.keys())  # feed-forward pixel policies

    @torch.no_grad()
    def forward() -> int:
        (ac.rollout if fused else ac.policy)(step_td.clone())
        return n_envs

    forward()
    fwd_fps = _rate(forward, seconds)

    pixels = torch.randint(0, 256, (mb, *obs_shape), dtype=torch.uint8)
    train_step = minibatch_train_step(ac, cfg, {"pixels": pixels})
    train_step()
    train_fps = _rate(train_step, seconds)
    parts = {"env_ms": 1e3 / env_fps, "forward_ms": 1e3 / fwd_fps, "train_ms": 1e3 / train_fps}
    update = int(algo.epochs) * parts["train_ms"]
    serial = 1e3 / (parts["env_ms"] + parts["forward_ms"] + update)
    workers = max(1, int(cfg.env.workers))
    parallel = 1e3 / (max(parts["env_ms"] / workers, parts["forward_ms"]) + update)
    return serial, parallel, parts


def run(cfg: DictConfig) -> dict[str, Any]:
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.train.threads or os.cpu_count() or 1))
    results: dict[str, float] = {}
    _say(f"machine: {machine_line()}")  # every figure below is of this machine: compare ratios
    if cfg.suite in ("env", "all"):
        results.update(bench_env(cfg))
    if cfg.suite in ("ppo", "all"):
        results.update(bench_ppo(cfg, run_dir))
    if cfg.suite in ("gaze", "all"):
        results.update(bench_gaze(cfg, run_dir))
    if cfg.suite in ("frozen", "all"):
        results.update(bench_frozen(cfg, run_dir))
    if cfg.suite in ("data", "all"):
        results.update(bench_data(cfg, run_dir))
    write_json_atomic(run_dir / "bench.json", results)
    write_summary(cfg, results)
    return results
