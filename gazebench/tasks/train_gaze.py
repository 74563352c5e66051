"""`gazebench train-gaze`: train a gaze model. `run(cfg)` is callable in-process by tests.

- Image heatmap models (`gaze_model=fast_heatmap|resnet_heatmap`) train on SALICON-layout data
  (`dataset=salicon dataset.root=...`); with `dataset.root=null` a kitchen-gaze set is written
  into the run dir first, so the command works offline out of the box.
- Atari gaze nets (`gaze_model=agil|tgaze`) train on Atari-HEAD (`dataset=atari_head
  dataset.root=... dataset.game=breakout`), split by load_trial chains (`dataset.split_seed`)
  and preprocessed into a cache; with `dataset.root=null` a synthetic set is written once under
  `dataset.cache_dir`, the same one train-tagil reads.

Outputs in the run dir: `gaze.pt` (`gazebench.gaze.models.to_checkpoint`: the model's name,
kind "image" or "atari", constructor kwargs and weights, plus the input resolution, the final
metrics and the config; load it with `from_checkpoint(path, kind=...)`), one checkpoint of the
same format per epoch under checkpoints/, metrics.jsonl, TensorBoard logs and summary.json.
"""

from __future__ import annotations

import contextlib
import logging
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch
from hydra.utils import get_class, instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from gazebench.gaze.data import DatasetError
from gazebench.gaze.models import (
    ATARI_KIND,
    DECODER_STRIDES,
    GAZE_MODELS,
    IMAGE_KIND,
    PRIORS,
    RESNET_DECODERS,
    FastHeatmap,
    GazeModel,
    ResNetHeatmap,
    to_checkpoint,
)
from gazebench.gaze.train import (
    IMAGE_LOSSES,
    LR_SCHEDULES,
    SMOTE_MODES,
    AtariGazeData,
    DifficultySettings,
    GazeTrainSettings,
    atari_fixation_maps,
    train_atari_model,
    train_image_model,
)
from gazebench.runtime.checkpoint import (
    Checkpointer,
    config_for_resume,
    save_checkpoint,
)
from gazebench.runtime.device import resolve_device
from gazebench.runtime.errors import ConfigError, GazebenchError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.metrics_log import MetricLogger
from gazebench.runtime.seeding import seed_everything
from gazebench.runtime.validate import require_bool, require_choice, require_int, require_number
from gazebench.tasks.registry import RENAMED_GROUPS

log = logging.getLogger(__name__)
GAZE_FILE = "gaze.pt"
DATASET_KINDS = {"salicon": IMAGE_KIND, "atari_head": ATARI_KIND}
# Keys of a conf/model/*.yaml that describe the model rather than construct it.
_MODEL_META_KEYS = (
    "name",
    "default_loss",
    "default_smote",
    "default_epochs",
    "default_lr_schedule",
)
# The smallest input each model's convolutions accept: AGIL's encoder (8/4, 4/2, 3/1) needs 36
# px; ResNet18 downsamples 32 times; FastHeatmap 8 times.
_FLOW_CHANNELS = {"dxdy": 2, "magnitude": 1}


def _model_class(cfg: DictConfig) -> type[GazeModel]:
    target = OmegaConf.select(cfg, "gaze_model._target_")
    try:
        cls = get_class(str(target))
    except Exception as e:  # hydra raises ImportError or ValueError wrapped variously
        raise ConfigError(f"gaze_model._target_={target!r}: cannot be imported") from e
    if cls not in GAZE_MODELS.values():
        raise ConfigError(
            f"gaze_model._target_={target!r}: not a gaze model; known: {', '.join(GAZE_MODELS)}"
        )
    return cls


def _validate_image_dataset(cfg: DictConfig, cls: type[GazeModel]) -> None:
    require_int(cfg, "dataset.resolution", minimum=cls.min_resolution)
    require_number(cfg, "dataset.sigma_px", low=0.0)
    require_bool(cfg, "dataset.use_maps")
    root = OmegaConf.select(cfg, "dataset.root")
    if root is not None:
        if not Path(str(root)).is_dir():
            raise ConfigError(f"dataset.root={root}: no such folder")
        return
    from gazebench.envs.factory import validate_env_config
    from gazebench.gaze.data.kitchen_gaze import validate_kitchen_gaze_config

    validate_env_config(cfg.env)
    validate_kitchen_gaze_config(cfg, "dataset.generate.")


def _validate_atari_dataset(cfg: DictConfig, cls: type[GazeModel]) -> None:
    from gazebench.gaze.data.atari_cache import validate_atari_head_config

    with _dataset_errors():
        validate_atari_head_config(cfg, cls.min_resolution)
    flow_mode = str(cfg.dataset.flow_mode)
    if "flow_channels" in cfg.gaze_model:  # both Atari nets have flow and saliency branches
        flow = require_int(cfg, "gaze_model.flow_channels", minimum=0)
        if flow not in (0, _FLOW_CHANNELS[flow_mode]):
            raise ConfigError(
                f"gaze_model.flow_channels={flow}: dataset.flow_mode={flow_mode} gives "
                f"{_FLOW_CHANNELS[flow_mode]} flow channels (or use 0 to drop the branch)"
            )
        require_choice(cfg, "gaze_model.saliency_channels", (0, 1))


def _normalise_game(cfg: DictConfig) -> None:
    """Carry dataset.game in ALE's spelling from here on (any spelling is accepted)."""
    from gazebench.gaze.data.atari_head import ale_game_name

    with open_dict(cfg):
        cfg.dataset.game = ale_game_name(str(cfg.dataset.game))


# Keys a resumption may change: the run's length, checkpointing, logging, speed, the device.
_RESUME_FREE_KEYS = (
    "resume",
    "name",
    "gaze_train.epochs",
    "gaze_train.images",
    "train.keep_checkpoints",
    "train.threads",
    "train.tensorboard",
    "train.device",
    "dataset.threads",
    "dataset.cache_dir",
)


# Keys added since runs were first recorded, with the value a run made before them had.
_ADDED_KEYS = {"gaze_train.shift": 0, "gaze_model.prior": "none"}


def _load_resume(cfg: DictConfig) -> dict[str, Any] | None:
    """The epoch checkpoint `resume=` names (a run dir: its latest), checked against `cfg`."""
    if not cfg.get("resume"):
        return None
    if _model_class(cfg).kind == ATARI_KIND:
        _normalise_game(cfg)  # as the saved config has it
    return Checkpointer.load_resume(
        cfg,
        _RESUME_FREE_KEYS,
        config_key="resume_config",
        what="a train-gaze epoch checkpoint (checkpoints/epoch_*.pt of a run dir); a gaze.pt "
        "is a finished model",
        renamed=RENAMED_GROUPS,  # a run made before conf/model/ became conf/gaze_model/
        added=_ADDED_KEYS,
    )


def validate(cfg: DictConfig) -> None:
    resolve_device(cfg.train.get("device"), "train.device")
    _load_resume(cfg)
    name = require_choice(cfg, "gaze_model.name", GAZE_MODELS)
    cls = _model_class(cfg)
    if cls.model_name != name:
        raise ConfigError(f"gaze_model.name={name!r}: gaze_model._target_ builds {cls.model_name}")
    if issubclass(cls, FastHeatmap):
        require_int(cfg, "gaze_model.width", minimum=1)
        require_choice(cfg, "gaze_model.decoder_stride", DECODER_STRIDES)
    if issubclass(cls, ResNetHeatmap):
        require_choice(cfg, "gaze_model.decoder", RESNET_DECODERS)
    if issubclass(cls, (FastHeatmap, ResNetHeatmap)):
        require_choice(cfg, "gaze_model.prior", PRIORS)
    dataset = require_choice(cfg, "dataset.name", DATASET_KINDS)
    if cls.kind != DATASET_KINDS[dataset]:
        fits = [d for d, k in DATASET_KINDS.items() if k == cls.kind]
        models = [m for m, c in GAZE_MODELS.items() if c.kind == DATASET_KINDS[dataset]]
        raise ConfigError(
            f"gaze_model={name} is an {cls.kind} gaze model and cannot train on dataset={dataset} "
            f"({DATASET_KINDS[dataset]} data); use dataset={'|'.join(fits)} or "
            f"gaze_model={'|'.join(models)}"
        )
    loss = require_choice(cfg, "loss", IMAGE_LOSSES)
    if cls.kind == ATARI_KIND and loss != "kl":
        raise ConfigError(
            f"loss={loss}: gaze_model={name} predicts a spatial log-softmax and trains with loss=kl"
        )
    smote = require_choice(cfg, "smote", SMOTE_MODES)
    if smote != "none" and not cls.has_difficulty:
        with_head = [m for m, c in GAZE_MODELS.items() if c.has_difficulty]
        raise ConfigError(
            f"smote={smote}: only gaze_model={'|'.join(with_head)} has a difficulty head to "
            "oversample hard states for"
        )
    require_int(cfg, "gaze_train.epochs", minimum=1)
    require_choice(cfg, "gaze_train.lr_schedule", LR_SCHEDULES)
    require_int(cfg, "gaze_train.batch_size", minimum=1)
    require_number(cfg, "gaze_train.lr", low=0.0, low_inclusive=False)
    require_number(cfg, "gaze_train.weight_decay", low=0.0)
    require_int(cfg, "gaze_train.images", minimum=0)
    require_int(cfg, "train.keep_checkpoints", minimum=1)
    require_bool(cfg, "train.tensorboard")
    require_bool(cfg, "gaze_train.hflip")
    shift = require_int(cfg, "gaze_train.shift", minimum=0)
    if shift and cls.kind == IMAGE_KIND:
        raise ConfigError(
            f"gaze_train.shift={shift}: only the Atari gaze models (agil, tgaze) shift their "
            "inputs; an image model's map depends on where in the frame a pixel is (its centre "
            "bias), so use gaze_train.hflip"
        )
    if OmegaConf.select(cfg, "train.threads") is not None:
        require_int(cfg, "train.threads", minimum=1)
    if cls.has_difficulty:
        for key in ("kl_weight", "focal_weight", "focal_gamma", "weight_decay"):
            require_number(cfg, f"difficulty.{key}", low=0.0)
        if cfg.difficulty.focal_alpha is not None:
            require_number(cfg, "difficulty.focal_alpha", 0.0, 1.0)
        require_number(cfg, "difficulty.smote_increase", low=0.0)
        require_int(cfg, "difficulty.smote_k_neighbors", minimum=1)
        if OmegaConf.select(cfg, "difficulty.min_predicted_hard_ratio") is not None:
            require_number(cfg, "difficulty.min_predicted_hard_ratio", low=0.0)
    if cls.kind == IMAGE_KIND:
        _validate_image_dataset(cfg, cls)
    else:
        _validate_atari_dataset(cfg, cls)


@contextlib.contextmanager
def _dataset_errors() -> Iterator[None]:
    """A dataset problem (a missing folder, an empty split, a bad row) is one line, exit 2."""
    try:
        yield
    except DatasetError as e:
        raise GazebenchError(str(e)) from e


def _image_data(cfg: DictConfig, run_dir: Path) -> tuple[Any, Any, dict[str, Any]]:
    from gazebench.envs.factory import env_kwargs
    from gazebench.gaze.data.kitchen_gaze import kitchen_gaze_from_config
    from gazebench.gaze.data.salicon import SaliconDataset

    ds = cfg.dataset
    info: dict[str, Any] = {"name": ds.name}
    if ds.root is None:
        root = run_dir / "kitchen_gaze"
        t0 = time.perf_counter()
        written = kitchen_gaze_from_config(ds.generate, env_kwargs(cfg.env), root, int(cfg.seed))
        log.info(
            "wrote a kitchen-gaze set to %s in %.1f s: %s images, target visible in %s",
            root,
            time.perf_counter() - t0,
            written.counts,
            written.target_visible,
        )
        info["generated"] = True
    else:
        root = Path(str(ds.root))
        info["generated"] = False
    info["root"] = str(root)
    kwargs = {"resolution": int(ds.resolution), "sigma_px": float(ds.sigma_px)}
    train = SaliconDataset(root, "train", use_maps=bool(ds.use_maps), **kwargs)
    val = SaliconDataset(root, "val", use_maps=bool(ds.use_maps), **kwargs)
    info["images"] = {"train": len(train), "val": len(val)}
    return train, val, info


def _observer_ceiling(val_set: Any, batch_size: int) -> dict[str, float]:
    """eval/ceiling_*: a kitchen-gaze set's own observer scored on its val split ({} for data
    without observer maps, such as the real SALICON)."""
    from gazebench.gaze.data.kitchen_gaze import observer_ceiling

    return {f"eval/{k}": v for k, v in observer_ceiling(val_set, batch_size=batch_size).items()}


def _print_image_result(metrics: dict[str, float]) -> None:
    shown = ("auc_judd", "cc", "auc_borji", "sauc", "nss", "kl")
    line = " ".join(f"{k}={metrics[f'eval/{k}']:.3f}" for k in shown if f"eval/{k}" in metrics)
    ceiling = " ".join(
        f"{k}={metrics[f'eval/ceiling_{k}']:.3f}" for k in shown if f"eval/ceiling_{k}" in metrics
    )
    blurred = metrics.get("eval/ceiling_auc_judd_blurred")
    if blurred is not None:  # the optimum of loss=kl / mse: the blurred maps' own AUC-Judd
        ceiling += f" (of its blurred maps: auc_judd={blurred:.3f})"
    print(f"validation: {line}" + (f" | observer ceiling: {ceiling}" if ceiling else ""))


def _atari_data(cfg: DictConfig) -> tuple[AtariGazeData, dict[str, Any]]:
    from gazebench.gaze.data.atari_cache import load_atari_head_split
    from gazebench.gaze.train import tagil_target_masks

    ds = cfg.dataset
    split = load_atari_head_split(ds, val_labels=True)
    arrays = split.arrays
    train_rows, val_rows = split.train_val_rows(arrays.has_gaze)
    for name, rows in (("train", train_rows), ("val", val_rows)):
        if not len(rows):
            raise DatasetError(
                f"dataset split '{name}' of {split.root} (game {split.game}) is empty: "
                "none of its frames has gaze samples"
            )
    val_fixations = atari_fixation_maps(split.val_labels, arrays, val_rows)
    tagil_masks = tagil_target_masks(split.val_labels, arrays, val_rows)
    hard = arrays.hard(float(ds.hard_threshold_ms))
    info: dict[str, Any] = {
        "name": ds.name,
        "game": str(ds.game),
        "generated": split.synthetic,
        "root": str(split.root),
        "cache": str(arrays.path),
        "absent_trials": split.absent_trials,
        "trials": {
            "train": [t.trial_id for t in split.train_trials],
            "val": [t.trial_id for t in split.val_trials],
        },
        "frames": {"train": int(len(train_rows)), "val": int(len(val_rows))},
        "hard_states": {"train": int(hard[train_rows].sum()), "val": int(hard[val_rows].sum())},
        "hard_fraction": {
            "train": float(hard[train_rows].mean()),
            "val": float(hard[val_rows].mean()),
        },
    }
    data = AtariGazeData(arrays, train_rows, val_rows, val_fixations, hard, tagil_masks)
    return data, info


def _check_difficulty_head(metrics: dict[str, float], min_ratio: float | None) -> None:
    """Fail the run (one line, exit 2) when the difficulty head predicts fewer hard validation
    states than `min_ratio` times the true share: it has collapsed towards "easy", and TAGIL on
    it would be AGIL."""
    if min_ratio is None:
        return
    predicted = metrics["eval/predicted_hard_fraction"]
    true = metrics["eval/hard_fraction"]
    if not predicted >= float(min_ratio) * true:  # NaN fails too
        raise GazebenchError(
            f"the T-Gaze difficulty head has collapsed: it calls {predicted:.3f} of the "
            f"validation states hard, the labels {true:.3f}, less than "
            f"difficulty.min_predicted_hard_ratio={float(min_ratio):g} times that; train longer "
            "(gaze_train.epochs), on more data (dataset.synth.frames) or with smote"
        )


def _build_model(cfg: DictConfig) -> GazeModel:
    from hydra.errors import InstantiationException

    kwargs = OmegaConf.to_container(cfg.gaze_model, resolve=True)
    for key in _MODEL_META_KEYS:
        kwargs.pop(key, None)
    try:
        return instantiate(kwargs)
    except InstantiationException as e:
        if isinstance(e.__cause__, GazebenchError):  # e.g. a model.weights file that is missing
            raise e.__cause__ from None
        raise


def default_image_model(resolution: int) -> GazeModel:
    """The gaze model the default `train-gaze` trains (conf/train_gaze.yaml's gaze_model),
    freshly initialised at `resolution`: what a bench times when no trained model fits."""
    from gazebench.runtime.hydra_entry import composed_node

    overrides = [f"dataset.resolution={int(resolution)}"]
    node = composed_node("train_gaze", "gaze_model", overrides, resolve=True)
    return _build_model(OmegaConf.create({"gaze_model": node}))


def run(cfg: DictConfig) -> dict[str, Any]:
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.train.threads or os.cpu_count() or 1))
    seed_everything(int(cfg.seed))
    cls = _model_class(cfg)
    started = time.perf_counter()
    device = resolve_device(cfg.train.get("device"), "train.device")
    saved = _load_resume(cfg)  # a bad resume= fails before anything is written
    model = _build_model(cfg)  # first: a bad model.weights fails before any data is written
    resume = None
    if saved is not None:
        model.load_state_dict(saved["state_dict"])
        resume = {**saved["trainer"], "metrics": saved["metrics"]}
        Checkpointer.copy_metrics(saved, run_dir, saved["epoch"])
        log.info("resuming %s after epoch %d", cfg.resume, saved["epoch"])
    model.to(device)
    with _dataset_errors():
        if cls.kind == IMAGE_KIND:
            train_set, val_set, data_info = _image_data(cfg, run_dir)
            ceiling = _observer_ceiling(val_set, int(cfg.gaze_train.batch_size))
        else:
            _normalise_game(cfg)
            atari, data_info = _atari_data(cfg)
    settings = GazeTrainSettings(
        epochs=int(cfg.gaze_train.epochs),
        batch_size=int(cfg.gaze_train.batch_size),
        lr=float(cfg.gaze_train.lr),
        weight_decay=float(cfg.gaze_train.weight_decay),
        images=int(cfg.gaze_train.images),
        seed=int(cfg.seed),
        device=device,
        hflip=bool(cfg.gaze_train.get("hflip", False)),
        shift=int(cfg.gaze_train.get("shift", 0)),
        lr_schedule=str(cfg.gaze_train.get("lr_schedule", "constant")),
    )
    config = OmegaConf.to_container(cfg, resolve=True)
    config.pop("paths", None)
    resolution = int(cfg.dataset.resolution)

    resume_config = config_for_resume(cfg)

    def payload(epoch: int, metrics: dict[str, float]) -> dict[str, Any]:
        return {
            **to_checkpoint(model),
            "resolution": resolution,
            "epoch": epoch,
            "metrics": {k: float(v) for k, v in metrics.items()},
            "config": config,
        }

    checkpoints = Checkpointer(run_dir, "epoch_{:03d}.pt", int(cfg.train.keep_checkpoints))

    def on_epoch(epoch: int, metrics: dict[str, float], trainer: dict[str, Any]) -> None:
        # an epoch checkpoint also holds what `resume=` needs to go on exactly
        extra = {"trainer": trainer, "resume_config": resume_config, "run_dir": str(run_dir)}
        checkpoints.save(epoch, {**payload(epoch, metrics), **extra})

    log.info("gaze model: %s (%s), data: %s", cls.model_name, cls.kind, data_info)
    logger = MetricLogger(
        run_dir,
        tensorboard=bool(cfg.train.tensorboard),
        purge_step=int(saved["epoch"]) + 1 if saved is not None else None,
    )
    try:
        with _dataset_errors():
            if cls.kind == IMAGE_KIND:
                metrics = train_image_model(
                    model,
                    train_set,
                    val_set,
                    str(cfg.loss),
                    settings,
                    logger,
                    on_epoch,
                    ceiling,
                    resume=resume,
                )
            else:
                diff = None
                if cls.has_difficulty:
                    d = cfg.difficulty
                    diff = DifficultySettings(
                        hard_threshold_ms=float(cfg.dataset.hard_threshold_ms),
                        kl_weight=float(d.kl_weight),
                        focal_weight=float(d.focal_weight),
                        focal_alpha=None if d.focal_alpha is None else float(d.focal_alpha),
                        focal_gamma=float(d.focal_gamma),
                        weight_decay=float(d.weight_decay),
                        smote=str(cfg.smote),
                        smote_increase=float(d.smote_increase),
                        smote_k_neighbors=int(d.smote_k_neighbors),
                    )
                metrics = train_atari_model(
                    model, atari, settings, diff, logger, on_epoch, resume=resume
                )
    finally:
        logger.close()
    if "eval/predicted_hard_fraction" in metrics:
        log.info(
            "difficulty head: predicts %.3f of validation states hard (true %.3f), recall %.3f, "
            "ROC AUC %.3f (0.5 is chance)",
            metrics["eval/predicted_hard_fraction"],
            metrics["eval/hard_fraction"],
            metrics["eval/hard_recall"],
            metrics["eval/hard_auc"],
        )
    if cls.has_difficulty:
        _check_difficulty_head(metrics, cfg.difficulty.get("min_predicted_hard_ratio"))
    gaze_path = save_checkpoint(run_dir / GAZE_FILE, payload(settings.epochs, metrics))
    write_summary(
        cfg,
        metrics,
        model=cls.model_name,
        kind=cls.kind,
        gaze_checkpoint=str(gaze_path),
        epochs=settings.epochs,
        dataset=data_info,
        wall_s=time.perf_counter() - started,
        **({"smote": str(cfg.smote)} if cls.kind == ATARI_KIND else {}),
    )
    if cls.kind == IMAGE_KIND:
        _print_image_result(metrics)
    return metrics
