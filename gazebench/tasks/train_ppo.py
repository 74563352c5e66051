"""`gazebench train-ppo`: PPO on KitchenSearch. `run(cfg)` is callable in-process by tests."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig

from gazebench.algos import ppo
from gazebench.algos.ppo_env import make_ppo_env
from gazebench.envs.factory import validate_env_config
from gazebench.gaze.provider import resolve_gaze
from gazebench.models.factory import make_actor_critic, make_frozen_features
from gazebench.models.policy import PRECISIONS
from gazebench.runtime.checkpoint import (
    LATEST,
    Checkpointer,
    config_for_resume,
    load_checkpoint,
)
from gazebench.runtime.device import resolve_device
from gazebench.runtime.errors import CheckpointError, ConfigError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.metrics_log import MetricLogger
from gazebench.runtime.plots import plot_learning_curve
from gazebench.runtime.progress import TrainProgress
from gazebench.runtime.seeding import rng_state, seed_everything
from gazebench.runtime.validate import require_choice, require_int, require_number

log = logging.getLogger(__name__)
CHECKPOINT_KIND = "ppo"
# conf/policy is shared with eval (the policy it plays); PPO takes only its actor-critic heads.
GROUP_CHOICES = {"policy": ("actor_critic",)}
# Keys that may differ between a run and its resumption (total_frames: to extend a run).
_RESUME_FREE_KEYS = (
    "resume",
    "paths",
    "gaze._target_",  # runs from before conf/gaze/*.yaml named its class (gaze.source still counts)
    "name",
    "train.total_frames",
    "train.device",
    "train.progress",
    "train.tensorboard",
    "train.checkpoint_every_updates",
    "train.keep_checkpoints",
)


def validate(cfg: DictConfig) -> None:
    validate_env_config(cfg.env)
    require_int(cfg, "train.total_frames", minimum=1)
    require_int(cfg, "train.checkpoint_every_updates", minimum=1)
    require_int(cfg, "train.keep_checkpoints", minimum=1)
    require_choice(cfg, "train.precision", PRECISIONS)
    resolve_device(cfg.train.get("device"), "train.device")
    ppo.validate_algo(cfg)
    validate_gaze(cfg)
    load_resume(cfg)


def load_resume(cfg: DictConfig) -> dict | None:
    """The checkpoint `resume=` names, its config checked against this one. A run may be
    extended (a larger train.total_frames), except on a linear lr: that anneals over
    train.total_frames, so the first part would have followed another schedule."""
    resume = Checkpointer.load_resume(cfg, _RESUME_FREE_KEYS, kind=CHECKPOINT_KIND)
    if resume is None or cfg.algo.lr.kind == "constant":
        return resume
    saved = (resume.get("config") or {}).get("train", {}).get("total_frames")
    if saved is not None and int(saved) != int(cfg.train.total_frames):
        raise ConfigError(
            f"train.total_frames={cfg.train.total_frames}: resume={cfg.resume} was trained "
            f"toward {saved} on algo.lr.kind={cfg.algo.lr.kind}, which anneals over "
            f"train.total_frames; resume with train.total_frames={saved}, or start a run "
            "with the new total (algo.lr.kind=constant runs can be extended)"
        )
    return resume


def validate_gaze(cfg: DictConfig) -> None:
    """Fusion, gaze source and gaze reward must fit together; a learned source must load."""
    from hydra.utils import get_class

    from gazebench.gaze.provider import GAZE_SHAPINGS, SOURCES, gaze_class, make_gaze_source
    from gazebench.models.factory import frame_resolution, validate_fusion

    resolve_gaze(cfg)
    if cfg.gaze.get("_target_") is None:  # a shipped source by name (or an old run's config)
        source = require_choice(cfg, "gaze.source", SOURCES)
    else:  # any GazeSource subclass its conf/gaze/*.yaml names
        source = str(cfg.gaze.get("source"))
        gaze_class(cfg.gaze)
    scale = require_number(cfg, "reward.gaze_scale", low=0.0)
    require_number(cfg, "reward.gaze_threshold", 0.0, 1.0)
    if cfg.reward.get("gaze_shaping") is not None:  # configs recorded before it: dense
        require_choice(cfg, "reward.gaze_shaping", GAZE_SHAPINGS)
    validate_fusion(cfg)
    if source != "none" and not isinstance(frame_resolution(cfg), int):
        raise ConfigError(
            f"gaze={source}: gaze heatmaps are square, and env.width={cfg.env.width}, "
            f"env.height={cfg.env.height} are not; wide frames take gaze=none"
        )
    fusion = cfg.fusion._target_.rsplit(".", 1)[-1]
    if get_class(cfg.fusion._target_).uses_gaze and source == "none":
        raise ConfigError(
            f"fusion ({fusion}) needs a gaze source, but gaze=none: set gaze=learned|observer|saliency"
        )
    if scale > 0 and source == "none":
        raise ConfigError(
            f"reward.gaze_scale={scale:g} needs a gaze source: set gaze=learned|observer|saliency"
        )
    if source == "learned":
        make_gaze_source(
            cfg.gaze, int(cfg.env.resolution), int(cfg.seed), runs_dir=str(cfg.paths.runs_dir)
        )


def run(cfg: DictConfig) -> dict[str, Any]:
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.train.threads or os.cpu_count() or 1))
    seed_everything(int(cfg.seed))
    resolve_gaze(cfg)  # a no-op after validate: the config already names the gaze.pt
    resume = load_resume(cfg)

    device = resolve_device(cfg.train.get("device"), "train.device")
    frozen = make_frozen_features(cfg, device=device)  # None unless backbone.frozen=true
    env = make_ppo_env(cfg, seed=int(cfg.seed), device=device, frozen=frozen)
    n_actions = int(env.action_spec.space.n)
    ac = make_actor_critic(cfg, n_actions, device=device, frozen=frozen)
    log.info(
        "policy: %s%s, precision %s, on %s",
        cfg.backbone._target_.rsplit(".", 1)[-1],
        " (frozen: PPO trains the heads on its features)" if frozen is not None else "",
        cfg.train.precision,
        device,
    )
    optimizer = ppo.make_optimizer(ac.parameters(), cfg.algo)
    state = ppo.PPOState()
    rng = None
    if resume is not None:
        ac.modules().load_state_dict(resume["model"])
        optimizer.load_state_dict(resume["optimizer"])
        state = ppo.PPOState.from_checkpoint(resume["ppo_state"])
        rng = resume["rng"]
        if resume.get("env_state") is not None and hasattr(env, "load_state"):
            env.load_state(resume["env_state"])
        Checkpointer.copy_metrics(resume, run_dir, state.frames)
        log.info("resuming %s at update %d (%d frames)", cfg.resume, state.update, state.frames)

    checkpoints = Checkpointer(run_dir, "update_{:06d}.pt", int(cfg.train.keep_checkpoints))
    config_dict = config_for_resume(cfg)

    def checkpoint(s: ppo.PPOState) -> None:
        payload = {
            "kind": CHECKPOINT_KIND,
            "config": config_dict,
            "run_dir": str(run_dir),
            "model": ac.modules().state_dict(),
            "optimizer": optimizer.state_dict(),
            "ppo_state": s.to_checkpoint(),
            "rng": rng_state(),
            "env_state": env.get_state() if hasattr(env, "get_state") else None,
            "n_actions": n_actions,
        }
        checkpoints.save(s.update, payload)

    progress = TrainProgress(
        int(cfg.train.total_frames), enabled=bool(cfg.train.progress), start=state.frames
    )
    started = time.perf_counter()
    logger = MetricLogger(
        run_dir,
        tensorboard=bool(cfg.train.tensorboard),
        purge_step=state.frames + 1 if resume else None,
    )
    try:
        with progress:
            metrics = ppo.train(
                env,
                ac,
                cfg.algo,
                total_frames=int(cfg.train.total_frames),
                logger=logger,
                state=state,
                optimizer=optimizer,
                checkpoint=checkpoint,
                checkpoint_every=int(cfg.train.checkpoint_every_updates),
                on_update=progress.update,
                rng=rng,
                device=device,
                compile_update=bool(cfg.train.get("compile", False)),
            )
    finally:
        logger.close()
        env.close()
    curve = plot_learning_curve(
        run_dir / "metrics.jsonl", run_dir / "learning_curve.png", title=str(cfg.name)
    )
    write_summary(
        cfg,
        metrics,
        learning_curve=str(curve) if curve else None,
        frames=state.frames,
        updates=state.update,
        wall_s=state.wall_s,
        fps=state.frames / state.wall_s if state.wall_s > 0 else None,
        time_split=time_split(state),
        session_wall_s=time.perf_counter() - started,
        resumed_from=str(cfg.resume) if cfg.resume else None,
        checkpoint=str(checkpoints.dir / LATEST),
    )
    return metrics


def time_split(state: ppo.PPOState) -> dict[str, float]:
    """Seconds of the run's wall time spent collecting, updating and elsewhere (logging,
    checkpoints), each also as a fraction."""
    other = max(0.0, state.wall_s - state.collect_s - state.update_s)
    out = {"collect_s": state.collect_s, "update_s": state.update_s, "other_s": other}
    total = state.wall_s or 1.0
    out.update({f"{k[:-2]}_fraction": v / total for k, v in list(out.items())})
    return out


def load_policy_checkpoint(path: str, field: str = "checkpoint") -> dict:
    state = load_checkpoint(path, field=field)
    if state["kind"] != CHECKPOINT_KIND:
        raise CheckpointError(
            f"{field}={path}: is a {state['kind']!r} checkpoint, not a PPO policy"
        )
    return state
