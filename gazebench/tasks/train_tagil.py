"""`gazebench train-tagil`: behavioural cloning (BC, AGIL, TAGIL) from Atari-HEAD-format data.

`run(cfg)` is callable in-process by tests. Data: the `dataset:` group train-gaze reads
(conf/dataset/atari_head.yaml): `dataset.root` in the Atari-HEAD format, or, with
`dataset.root=null`, a synthetic set written once under `dataset.cache_dir` (the same
arguments write the same bytes, so runs, resumptions and train-gaze runs share it and its
preprocessing cache). `demos.*` is a deprecated spelling of `dataset.*`.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import torch
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from gazebench.algos import bc
from gazebench.envs.atari import NUM_ALE_ACTIONS
from gazebench.gaze.data import DatasetError
from gazebench.gaze.models import ATARI_KIND, from_checkpoint
from gazebench.models.bc_policy import MIN_RESOLUTION, GazePredictor
from gazebench.runtime.checkpoint import (
    LATEST,
    Checkpointer,
    config_for_resume,
    save_checkpoint,
)
from gazebench.runtime.device import resolve_device
from gazebench.runtime.errors import CheckpointError, ConfigError, GazebenchError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.metrics_log import MetricLogger
from gazebench.runtime.seeding import rng_state, seed_everything, set_rng_state
from gazebench.runtime.validate import require_choice, require_int, require_number
from gazebench.tasks.registry import RENAMED_GROUPS_OF

log = logging.getLogger(__name__)
CHECKPOINT_KIND = "bc_policy"
POLICY_FILE = "policy.pt"  # the best epoch's weights, the run's result
# Keys a resumption may change: the run's length, checkpointing, logging, speed, evaluation.
_RESUME_FREE_KEYS = (
    "resume",
    "name",
    "bc.epochs",
    "bc.checkpoint_every_epochs",
    "bc.cache_gaze",
    "train.keep_checkpoints",
    "train.threads",
    "train.tensorboard",
    "train.device",
    # their names before the one train: block (a run saved then still resumes)
    "bc.keep_checkpoints",
    "bc.threads",
    "bc.tensorboard",
    "dataset.cache_dir",
    "dataset.threads",
    "demos",
    "eval",
)
# demos.<key> (deprecated) -> dataset.<key>
_DEMOS_ALIAS = {
    **{
        k: k
        for k in (
            "root",
            "game",
            "on_error",
            "val_fraction",
            "split_seed",
            "resolution",
            "frame_stack",
            "flow_mode",
            "cache_dir",
            "threads",
        )
    },
    **{f"synthetic.{k}": f"synth.{k}" for k in ("trials", "frames", "frameskip", "seed")},
}
MONITORS = ("loss", "accuracy")
_DEPRECATIONS_SAID: set[str] = set()
_MAKE_GAZE = {
    "tgaze": "gazebench train-gaze gaze_model=tgaze dataset=atari_head",
    "agil": "gazebench train-gaze gaze_model=agil dataset=atari_head",
}


def apply_deprecated_demos(cfg: DictConfig) -> None:
    """Copy values set under the deprecated `demos.*` to `dataset.*`; one warning names them."""
    if OmegaConf.select(cfg, "demos") is None:
        return
    moved = []
    for old, new in _DEMOS_ALIAS.items():
        value = OmegaConf.select(cfg, f"demos.{old}")
        if value is None:
            continue
        moved.append(f"demos.{old} -> dataset.{new}")
        with open_dict(cfg):
            OmegaConf.update(cfg, f"dataset.{new}", value, merge=False)
            OmegaConf.update(cfg, f"demos.{old}", None, merge=False)
    message = "demos.* is deprecated; read as dataset.*: " + ", ".join(moved)
    if moved and message not in _DEPRECATIONS_SAID:  # once, though the CLI validates twice
        _DEPRECATIONS_SAID.add(message)
        log.warning(message)


def validate(cfg: DictConfig) -> None:
    from gazebench.gaze.data.atari_cache import validate_atari_head_config

    apply_deprecated_demos(cfg)
    dataset = OmegaConf.select(cfg, "dataset.name")
    if dataset != "atari_head":
        raise ConfigError(
            f"dataset={dataset}: train-tagil clones Atari demonstrations; use dataset=atari_head"
        )
    with _dataset_errors():
        game = validate_atari_head_config(cfg, MIN_RESOLUTION)
    with open_dict(cfg):
        cfg.dataset.game = game  # ALE's spelling from here on
    require_number(cfg, "dataset.hard_threshold_ms", low=0.0)
    require_int(cfg, "bc.epochs", minimum=1)
    require_int(cfg, "bc.batch_size", minimum=1)
    require_choice(cfg, "bc.monitor", MONITORS)
    if OmegaConf.select(cfg, "bc.patience") is not None:  # null: no early stopping
        require_int(cfg, "bc.patience", minimum=1)
    require_number(cfg, "bc.min_delta", low=0.0)
    require_int(cfg, "bc.checkpoint_every_epochs", minimum=1)
    if OmegaConf.select(cfg, "bc.cache_gaze") not in bc.GAZE_CACHE_MODES:
        raise ConfigError(
            f"bc.cache_gaze={OmegaConf.select(cfg, 'bc.cache_gaze')!r}: must be one of "
            "auto, true, false"
        )
    require_int(cfg, "train.keep_checkpoints", minimum=1)
    resolve_device(cfg.train.get("device"), "train.device")
    require_number(cfg, "bc.optimizer.lr", low=0.0, low_inclusive=False)
    require_number(cfg, "imitation.hard_weight", low=0.0, low_inclusive=False)
    require_int(cfg, "imitation.net.hidden_dim", minimum=1)
    require_number(cfg, "imitation.net.dropout", 0.0, 1.0, high_inclusive=False)
    rollouts = require_int(cfg, "eval.rollouts", minimum=0)
    require_int(cfg, "eval.max_steps", minimum=1)
    require_int(cfg, "eval.frameskip", minimum=1)
    require_number(cfg, "eval.repeat_action_probability", 0.0, 1.0)
    require_choice(cfg, "eval.policy_mode", bc.POLICY_MODES)
    if rollouts > 0:  # a missing ROM fails now, not after training
        from gazebench.envs.atari import check_atari_env

        check_atari_env(str(cfg.dataset.game), field=f"eval.rollouts={rollouts}")
    load_gaze(cfg)
    _load_resume(cfg)


@contextmanager
def _dataset_errors() -> Iterator[None]:
    """A loader's DatasetError (missing file, bad header or row, truncated archive) becomes a
    one-line GazebenchError: the CLI prints it, exits 2 and removes the run dir."""
    try:
        yield
    except DatasetError as e:
        raise GazebenchError(str(e)) from e


# -- gaze net --------------------------------------------------------------------------------
def load_gaze(cfg: DictConfig) -> GazePredictor | None:
    """The frozen gaze net the policy needs (None for one without gaze), checked against it."""
    need = bc.gaze_requirement(cfg.imitation)
    policy = cfg.imitation.name
    if need is None:
        if cfg.gaze.checkpoint is not None:
            log.info("imitation=%s reads no gaze; gaze.checkpoint is not used", policy)
        return None
    if cfg.gaze.checkpoint is None:
        raise ConfigError(
            f"imitation={policy} needs gaze.checkpoint=<train-gaze run>; make one with: "
            f"{_MAKE_GAZE[need]}"
        )
    from gazebench.gaze.provider import resolve_gaze_checkpoint

    path = resolve_gaze_checkpoint(
        cfg.gaze.checkpoint, field="gaze.checkpoint", runs_dir=str(cfg.paths.runs_dir)
    )
    try:
        gaze = GazePredictor(from_checkpoint(path, kind=ATARI_KIND), source=str(path))
    except CheckpointError as e:
        raise CheckpointError(f"gaze.checkpoint: {e}") from e
    if need == "tgaze" and not gaze.has_difficulty:
        raise CheckpointError(
            f"gaze.checkpoint={path}: holds a gaze net without a difficulty head, but "
            f"imitation={policy} needs a T-Gaze one; make one with: {_MAKE_GAZE['tgaze']}"
        )
    if gaze.in_frames != int(cfg.dataset.frame_stack):
        raise ConfigError(
            f"gaze.checkpoint={path}: the gaze net reads {gaze.in_frames} frames but "
            f"dataset.frame_stack={cfg.dataset.frame_stack}"
        )
    flow_channels = 2 if cfg.dataset.flow_mode == "dxdy" else 1
    if gaze.needs_motion and gaze.flow_channels not in (0, flow_channels):
        raise ConfigError(
            f"gaze.checkpoint={path}: the gaze net reads {gaze.flow_channels} flow channel(s) "
            f"but dataset.flow_mode={cfg.dataset.flow_mode} gives {flow_channels}; set "
            f"dataset.flow_mode={'dxdy' if gaze.flow_channels == 2 else 'magnitude'}"
        )
    return gaze


# -- demonstrations --------------------------------------------------------------------------
def load_demos(cfg: DictConfig) -> tuple[bc.Demos, dict[str, Any]]:
    """Split the trials by chain, preprocess (or open the cache), and pick the valid rows."""
    from gazebench.gaze.data.atari_cache import load_atari_head_split

    d = cfg.dataset
    with _dataset_errors():
        split = load_atari_head_split(d)
    arrays = split.arrays
    train_rows, val_rows = split.train_val_rows(arrays.valid)
    for name, rows in (("train", train_rows), ("validation", val_rows)):
        if len(rows) == 0:
            raise ConfigError(f"dataset: the {name} trials have no row with an action")
    threshold = float(d.hard_threshold_ms)
    hard = arrays.hard(threshold)
    info = {
        "root": str(split.root),
        "game": split.game,
        "synthetic": split.synthetic,
        "absent_trials": split.absent_trials,
        "train_trials": [t.trial_id for t in split.train_trials],
        "val_trials": [t.trial_id for t in split.val_trials],
        "train_rows": len(train_rows),
        "val_rows": len(val_rows),
        "hard_fraction": float(hard[np.concatenate([train_rows, val_rows])].mean()),
        "cache": str(arrays.path),
        "skipped": int(arrays.meta.get("skipped", 0)),
    }
    return bc.Demos(arrays, train_rows, val_rows, threshold), info


def _gaze_table(
    cfg: DictConfig, gaze: GazePredictor | None, demos: bc.Demos, resolution: int
) -> dict[str, Any] | None:
    """Precompute the frozen gaze net's outputs when `bc.cache_gaze` asks (bc.GazeTable);
    what summary.json records of it (None: no gaze net, or computed per batch)."""
    if gaze is None:
        return None
    mode = cfg.bc.cache_gaze
    if not bc.wants_gaze_table(mode, demos, resolution):
        need = bc.gaze_table_bytes(demos, resolution) / 2**20
        reason = "bc.cache_gaze=false" if mode is False else f"it would need {need:.0f} MiB"
        log.info("gaze net outputs computed per batch (%s)", reason)
        return None
    demos.gaze_table = table = bc.precompute_gaze(gaze, demos, int(cfg.bc.batch_size))
    rows = len(table.mask)
    mib = table.nbytes / 2**20
    log.info(
        "gaze net outputs for %d rows precomputed in %.1f s (%.0f MiB)", rows, table.build_s, mib
    )
    return {"rows": rows, "mib": round(mib, 1), "build_s": round(table.build_s, 2)}


def _load_resume(cfg: DictConfig) -> dict | None:
    # a run made before the imitation nets moved out of conf/policy/ recorded them as `policy`
    return Checkpointer.load_resume(
        cfg, _RESUME_FREE_KEYS, kind=CHECKPOINT_KIND, renamed=RENAMED_GROUPS_OF["train-tagil"]
    )


# -- the command -----------------------------------------------------------------------------
def run(cfg: DictConfig) -> dict[str, Any]:
    validate(cfg)
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.train.threads or os.cpu_count() or 1))
    seed_everything(int(cfg.seed))
    resume = _load_resume(cfg)
    config_dict = config_for_resume(cfg)

    device = resolve_device(cfg.train.get("device"), "train.device")
    gaze = load_gaze(cfg)  # validate() checked it; this is the run's copy
    if gaze is not None:
        log.info("gaze net: %s from %s", type(gaze.model).__name__, gaze.source)
        gaze.to(device)
    demos, data_info = load_demos(cfg)
    demos.device = device
    resolution, frame_stack = int(cfg.dataset.resolution), int(cfg.dataset.frame_stack)
    gaze_cache = _gaze_table(cfg, gaze, demos, resolution)
    policy = instantiate(cfg.imitation.net)(
        in_frames=frame_stack, resolution=resolution, n_actions=NUM_ALE_ACTIONS
    ).to(device)
    optimizer = instantiate(cfg.bc.optimizer)(policy.parameters())
    generator = torch.Generator().manual_seed(int(cfg.seed))
    state = bc.BCState()
    if resume is not None:
        policy.load_state_dict(resume["model"])
        optimizer.load_state_dict(resume["optimizer"])
        generator.set_state(resume["generator"])
        state = bc.BCState.from_checkpoint(resume["bc_state"])
        set_rng_state(resume["rng"])
        Checkpointer.copy_metrics(resume, run_dir, state.epoch)
        log.info("resuming %s at epoch %d", cfg.resume, state.epoch)

    checkpoints = Checkpointer(run_dir, "epoch_{:05d}.pt", int(cfg.train.keep_checkpoints))
    gaze_path = gaze.source if gaze is not None else None

    # what rebuilds the policy for evaluation: net config, input shape, gaze net
    rebuild = {
        "kind": CHECKPOINT_KIND,
        "config": config_dict,
        "run_dir": str(run_dir),
        "policy": OmegaConf.to_container(cfg.imitation, resolve=True),
        "in_frames": frame_stack,
        "resolution": resolution,
        "n_actions": NUM_ALE_ACTIONS,
        "gaze_checkpoint": gaze_path,
    }

    def checkpoint(s: bc.BCState) -> None:
        payload = {
            **rebuild,
            "model": policy.state_dict(),
            "optimizer": optimizer.state_dict(),
            "generator": generator.get_state(),
            "bc_state": s.to_checkpoint(),
            "rng": rng_state(),
        }
        checkpoints.save(s.epoch, payload)

    started = time.perf_counter()
    logger = MetricLogger(
        run_dir,
        tensorboard=bool(cfg.train.tensorboard),
        purge_step=state.epoch + 1 if resume else None,
    )
    try:
        metrics = bc.train(
            policy,
            gaze,
            demos,
            optimizer,
            cfg.bc,
            float(cfg.imitation.hard_weight),
            logger,
            state,
            generator,
            checkpoint,
        )
        # the result is the best epoch's policy (early stopping keeps it): it is rolled out
        # and saved as policy.pt
        policy.load_state_dict(state.best_model)
        best_path = save_checkpoint(
            run_dir / POLICY_FILE,
            {**rebuild, "model": policy.state_dict(), "epoch": state.best_epoch},
        )
        if int(cfg.eval.rollouts) > 0:
            scores = bc.rollout_scores(
                policy,
                gaze,
                str(cfg.dataset.game),
                int(cfg.eval.rollouts),
                cfg.eval,
                resolution,
                frame_stack,
                str(cfg.dataset.flow_mode),
                seed=int(cfg.seed),
            )
            logger.log(state.epoch, scores)
            metrics.update(scores)
    finally:
        logger.close()
    metrics.update(
        {
            "train/epochs": state.epoch,
            "train/best_epoch": state.best_epoch,
            "train/stopped_early": float(state.stopped_early),
            "time/samples_per_s": state.samples / max(state.wall_s, 1e-9),
        }
    )
    write_summary(
        cfg,
        metrics,
        policy=str(cfg.imitation.name),
        epochs=state.epoch,
        best_epoch=state.best_epoch,
        stopped_early=state.stopped_early,
        # the epoch early stopping ended the run at (None: it ran all bc.epochs)
        stopped_epoch=state.epoch if state.stopped_early else None,
        early_stopping={
            "monitor": f"eval/{cfg.bc.monitor}",
            "patience": None if cfg.bc.patience is None else int(cfg.bc.patience),
            "min_delta": float(cfg.bc.min_delta),
        },
        samples=state.samples,
        wall_s=state.wall_s,
        session_wall_s=time.perf_counter() - started,
        data=data_info,
        gaze_checkpoint=gaze_path,
        gaze_cache=gaze_cache,
        resumed_from=str(cfg.resume) if cfg.resume else None,
        checkpoint=str(checkpoints.dir / LATEST),
        best_checkpoint=str(best_path),
    )
    return metrics
