"""Preprocess Atari-HEAD trials once into memory-mappable arrays, and reuse them.

A cache entry is a folder `<cache_dir>/atari_head-<game>-<key>/` of .npy files plus
`meta.json`. The key hashes the inputs (each label file's and archive's path, size and
modification time, or zip member CRC) and the settings, so a changed file or setting builds
a new entry and an unchanged one is only opened. An entry is built in a temporary folder and
renamed into place when complete, so an interrupted build never leaves a partial entry.

Arrays (F frames, R = resolution, all in label order, trial after trial):

    frames       (F, R, R) uint8     grayscale frames, stored once
    stack_index  (F, K) int32        rows of the K-frame stack ending at each row (oldest
                                      first), repeating a segment's first frame at its start
    flow         (F, C, R, R) float16 Farnebäck flow into each frame: C = 2 (dx, dy) or 1
    saliency     (F, R, R) float16   Itti-Koch saliency of the colour frame, in [0, 1]
    gaze         (F, R, R) float32   gaze map, sums to 1 (all zero where has_gaze is false)
    has_gaze, duration_ms, action, valid, trial_id, chain_id, episode_id, frame_id

A segment (for stacks and flow) starts at each trial and wherever the episode id changes.
`valid` marks rows with an action to imitate.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import re
import shutil
import tempfile
import time
import uuid
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gazebench.envs.atari import (
    ATARI_FRAME_HEIGHT,
    ATARI_FRAME_WIDTH,
    preprocess_frame,
    resize_frame,
)
from gazebench.gaze.data import DatasetError
from gazebench.gaze.data.atari_head import (
    HARD_THRESHOLD_MS,
    AtariHeadDataset,
    AtariHeadLabels,
    AtariHeadTrial,
    atari_head_gaze_sigma_px,
    decode_png,
    split_trials,
)
from gazebench.gaze.flow import FLOW_MODES, farneback_flow, farneback_flow_sequence, flow_features
from gazebench.gaze.heatmap import fixation_heatmaps, rescale_points
from gazebench.gaze.saliency import itti_koch_saliency_batch

logger = logging.getLogger(__name__)

CACHE_VERSION = 1
_DECODE_BATCH = 32  # frames per decode + saliency task
_CHUNK = 1024  # rows per copy / gaze-map chunk, bounding memory on long trials
_FLOW_STEP_PX = 2.0**-10  # stored flow resolution, ~0.001 px
_SALIENCY_STEP = 2.0**-12  # stored saliency resolution
_ARRAYS = (
    "frames",
    "stack_index",
    "flow",
    "saliency",
    "gaze",
    "has_gaze",
    "duration_ms",
    "action",
    "valid",
    "trial_id",
    "chain_id",
    "episode_id",
    "frame_id",
)


@dataclass(frozen=True)
class AtariPreprocessSettings:
    """What the cached arrays depend on (all but `threads`, which only sets the speed)."""

    resolution: int = 84
    frame_stack: int = 4
    flow_mode: str = "dxdy"
    # Gaze-map blur in map pixels; None = one visual degree as in Atari-HEAD/AGIL
    # (atari_head_gaze_sigma_px: (2.85, 2.93) px at 84×84).
    gaze_sigma_px: float | None = None
    threads: int = 2

    def __post_init__(self) -> None:
        if self.flow_mode not in FLOW_MODES:
            raise ValueError(
                f"flow_mode must be one of {', '.join(FLOW_MODES)}, got {self.flow_mode!r}"
            )
        if self.resolution < 16:
            raise ValueError(f"resolution must be >= 16, got {self.resolution}")
        if self.frame_stack < 1:
            raise ValueError(f"frame_stack must be >= 1, got {self.frame_stack}")
        if self.gaze_sigma_px is not None and self.gaze_sigma_px < 0:
            raise ValueError(f"gaze_sigma_px must be >= 0, got {self.gaze_sigma_px}")
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")

    def key_fields(self) -> dict[str, Any]:
        fields = asdict(self)
        fields.pop("threads")
        return fields

    def sigma_yx(self) -> tuple[float, float]:
        if self.gaze_sigma_px is None:
            return atari_head_gaze_sigma_px(self.resolution, self.resolution)
        return (float(self.gaze_sigma_px), float(self.gaze_sigma_px))


class AtariHeadArrays:
    """A cache entry's arrays, memory-mapped read-only; `len()` is the number of frames.

    `meta["skipped"]` is how many rows and frames the build left out under on_error="skip"
    (a cache hit reads no data, so the dataset's own count stays 0 then).
    """

    frames: np.ndarray
    stack_index: np.ndarray
    flow: np.ndarray
    saliency: np.ndarray
    gaze: np.ndarray
    has_gaze: np.ndarray
    duration_ms: np.ndarray
    action: np.ndarray
    valid: np.ndarray
    trial_id: np.ndarray
    chain_id: np.ndarray
    episode_id: np.ndarray
    frame_id: np.ndarray

    def __init__(self, path: Path, cache_hit: bool) -> None:
        self.path = Path(path)
        self.cache_hit = cache_hit
        self.meta: dict[str, Any] = json.loads((self.path / "meta.json").read_text())
        for name in _ARRAYS:
            setattr(self, name, np.load(self.path / f"{name}.npy", mmap_mode="r"))

    def __len__(self) -> int:
        return int(self.frames.shape[0])

    def stacks(self, rows: np.ndarray | Sequence[int]) -> np.ndarray:
        """(B, K, R, R) uint8 frame stacks ending at `rows`, built by indexing stored frames."""
        idx = self.stack_index[np.asarray(rows)]
        return self.frames[idx.reshape(-1)].reshape(*idx.shape, *self.frames.shape[1:])

    def hard(self, threshold_ms: float = HARD_THRESHOLD_MS) -> np.ndarray:
        """Rows whose reaction time exceeds the threshold (NaN durations are not hard)."""
        return np.nan_to_num(np.asarray(self.duration_ms), nan=-1.0) > threshold_ms

    def rows_of_trials(self, trial_ids: Sequence[int]) -> np.ndarray:
        """Row indices of the given trials (e.g. one side of `split_trials`)."""
        return np.flatnonzero(np.isin(np.asarray(self.trial_id), list(trial_ids)))


def cache_key(
    dataset: AtariHeadDataset, trials: Sequence[AtariHeadTrial], settings: AtariPreprocessSettings
) -> str:
    """Hex digest identifying the arrays these inputs and settings produce."""
    payload = {
        "version": CACHE_VERSION,
        "settings": settings.key_fields(),
        "on_error": dataset.on_error,
        "trials": [
            {
                "trial_id": t.trial_id,
                "chain_id": t.chain_id,
                "stem": t.stem,
                "source": dataset.source_signature(t),
            }
            for t in trials
        ],
    }
    blob = json.dumps(payload, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()


def load_or_build_cache(
    dataset: AtariHeadDataset,
    cache_dir: str | os.PathLike,
    settings: AtariPreprocessSettings | None = None,
    trials: Sequence[AtariHeadTrial] | None = None,
) -> AtariHeadArrays:
    """Open the cache entry for these trials and settings, building it first if needed.

    `trials` defaults to all of the dataset's trials. The result's `cache_hit` says whether
    the entry already existed.
    """
    settings = settings or AtariPreprocessSettings()
    trials = list(dataset.trials if trials is None else trials)
    if not trials:
        raise ValueError("load_or_build_cache needs at least one trial")
    key = cache_key(dataset, trials, settings)
    cache_dir = Path(cache_dir)
    game = re.sub(r"[^A-Za-z0-9_]", "_", dataset.game)
    final = cache_dir / f"atari_head-{game}-{key[:20]}"
    if (final / "meta.json").is_file():
        return AtariHeadArrays(final, cache_hit=True)
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(
        tempfile.mkdtemp(dir=cache_dir, prefix=f".building-{key[:12]}-{uuid.uuid4().hex[:6]}-")
    )
    try:
        _build(dataset, trials, settings, key, tmp)
        try:
            os.rename(tmp, final)
        except OSError:
            if not (final / "meta.json").is_file():  # not a concurrent build that won
                raise
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return AtariHeadArrays(final, cache_hit=False)


@dataclass
class AtariHeadSplit:
    """A dataset's cached arrays and its train / validation trials (whole load_trial chains)."""

    root: Path
    game: str  # as meta_data.csv names it, e.g. "breakout", "ms_pacman"
    synthetic: bool
    arrays: AtariHeadArrays
    train_trials: list[AtariHeadTrial]
    val_trials: list[AtariHeadTrial]
    val_labels: dict[int, AtariHeadLabels]  # trial id -> labels, when asked for
    absent_trials: int  # listed in meta_data.csv, not downloaded

    def rows(self, trials: Sequence[AtariHeadTrial]) -> np.ndarray:
        return self.arrays.rows_of_trials([t.trial_id for t in trials])

    def train_val_rows(self, keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row indices of the train and of the validation trials where the mask `keep` holds."""
        keep = np.asarray(keep)
        train, val = self.rows(self.train_trials), self.rows(self.val_trials)
        return train[keep[train]], val[keep[val]]


def load_atari_head_split(node: Any, val_labels: bool = False) -> AtariHeadSplit:
    """Open the data a conf/dataset/atari_head node names, split it and preprocess it once.

    `node.root` null: the synthetic set of `node.synth` (written once under `node.cache_dir`,
    `atari_synth.synthetic_root`). The trials are split by whole load_trial chains with
    `node.split_seed`; a split without validation trials is a `DatasetError`. With
    `val_labels`, the validation trials' labels are read too (gaze samples for the metrics).
    """
    from gazebench.gaze.data.atari_synth import synthetic_root

    synthetic = node.root is None
    if synthetic:
        root = synthetic_root(node.synth, int(node.synth.seed), node.cache_dir)
    else:
        root = Path(str(node.root)).expanduser()
    settings = AtariPreprocessSettings(
        resolution=int(node.resolution),
        frame_stack=int(node.frame_stack),
        flow_mode=str(node.flow_mode),
        gaze_sigma_px=None if node.gaze_sigma_px is None else float(node.gaze_sigma_px),
        threads=int(node.threads),
    )
    with AtariHeadDataset(root, str(node.game), on_error=str(node.on_error)) as dataset:
        train, val = split_trials(dataset.trials, float(node.val_fraction), int(node.split_seed))
        if not val:
            chains = len({t.chain_id for t in dataset.trials})
            raise DatasetError(
                f"dataset split 'val' of {root} (game {dataset.game}) is empty: its "
                f"{len(dataset.trials)} trials form {chains} load_trial chain(s), and a split "
                "needs at least two"
            )
        t0 = time.perf_counter()
        arrays = load_or_build_cache(dataset, node.cache_dir, settings)
        logger.info(
            "Atari-HEAD %s: %d frames, cache %s (%s, %.1f s)",
            dataset.game,
            len(arrays),
            arrays.path,
            "hit" if arrays.cache_hit else "built",
            time.perf_counter() - t0,
        )
        labels = {t.trial_id: dataset.read_labels(t) for t in val} if val_labels else {}
        return AtariHeadSplit(
            root=root,
            game=dataset.game,
            synthetic=synthetic,
            arrays=arrays,
            train_trials=train,
            val_trials=val,
            val_labels=labels,
            absent_trials=dataset.absent_trials,
        )


# A synthetic set chains trial 2 to trial 1, so it needs 3 trials for two chains.
_MIN_SYNTH_TRIALS = 3


def validate_atari_head_config(cfg: Any, min_resolution: int, key: str = "dataset") -> str:
    """Check the conf/dataset/atari_head node at `cfg.<key>`; return its game in ALE's spelling.

    Every problem is a one-line `ConfigError` naming the field (or, for a root that does not
    open, the loader's one-line `DatasetError`).
    """
    from omegaconf import OmegaConf

    from gazebench.gaze.data import ON_ERROR_CHOICES
    from gazebench.gaze.data.atari_head import ale_game_name, normalise_game_name
    from gazebench.gaze.data.atari_synth import synth_games
    from gazebench.runtime.errors import ConfigError
    from gazebench.runtime.validate import require_choice, require_int, require_number

    raw_game = str(OmegaConf.select(cfg, f"{key}.game"))
    try:
        game = ale_game_name(raw_game)
    except ValueError as e:
        raise ConfigError(f"{key}.game={raw_game!r}: {e}") from None
    require_int(cfg, f"{key}.resolution", minimum=min_resolution)
    require_int(cfg, f"{key}.frame_stack", minimum=1)
    require_number(cfg, f"{key}.val_fraction", 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    require_int(cfg, f"{key}.split_seed")
    require_choice(cfg, f"{key}.flow_mode", FLOW_MODES)
    require_choice(cfg, f"{key}.on_error", ON_ERROR_CHOICES)
    require_int(cfg, f"{key}.threads", minimum=1)
    require_number(cfg, f"{key}.hard_threshold_ms", low=0.0)
    if OmegaConf.select(cfg, f"{key}.gaze_sigma_px") is not None:
        require_number(cfg, f"{key}.gaze_sigma_px", low=0.0)
    root = OmegaConf.select(cfg, f"{key}.root")
    if root is not None:
        path = Path(str(root)).expanduser()
        if not path.is_dir():
            raise ConfigError(f"{key}.root={root}: no such folder")
        AtariHeadDataset(path, game, on_error=str(OmegaConf.select(cfg, f"{key}.on_error"))).close()
        return game
    games = synth_games()
    if normalise_game_name(game) not in {normalise_game_name(g) for g in games}:
        raise ConfigError(
            f"{key}.game={raw_game!r}: has no synthetic demonstrator to generate data with "
            f"({key}.root=null); choose one of {', '.join(games)} or set {key}.root"
        )
    trials = require_int(cfg, f"{key}.synth.trials", minimum=1)
    if trials < _MIN_SYNTH_TRIALS:
        raise ConfigError(
            f"{key}.synth.trials={trials}: a synthetic set needs >= {_MIN_SYNTH_TRIALS} trials "
            "for a train/val split by load_trial chains (trial 2 continues trial 1)"
        )
    if OmegaConf.select(cfg, f"{key}.synth.frames") is not None:  # null: the game's default
        require_int(cfg, f"{key}.synth.frames", minimum=1)
    require_int(cfg, f"{key}.synth.frameskip", minimum=1)
    require_int(cfg, f"{key}.synth.seed")
    require_number(cfg, f"{key}.synth.repeat_action_probability", 0.0, 1.0)
    return game


@dataclass
class _RawArrays:
    """Per-label-row outputs of the streaming pass, shared with the worker threads."""

    frames: np.ndarray  # (rows, R, R) uint8
    saliency: np.ndarray  # (rows, R, R) float16
    flow: np.ndarray  # (rows, C, R, R) float16
    flow_done: np.ndarray  # (rows,) bool: flow from the previous label row is in `flow`
    seg_start: np.ndarray  # (rows,) bool: no flow into this row
    resolution: int
    flow_mode: str


def _decode_batch(
    items: list[tuple[int, bytes]],
    where: str,
    frame_ids: list[str],
    offset: int,
    raw: _RawArrays,
) -> tuple[list[int], list[str]]:
    """Decode PNGs; store grayscale frames, colour saliency and the flow between consecutive
    rows of the batch (archives list frames in order, so nearly all pairs are found here and
    the flow work is spread over the pool with the rest). Returns rows done and errors."""
    rows, smalls, errors = [], [], []
    gray: dict[int, np.ndarray] = {}
    for row, data in items:
        try:
            rgb = decode_png(data, f"{where}: member {frame_ids[row]}.png")
        except DatasetError as exc:
            errors.append(str(exc))
            continue
        small = resize_frame(rgb, raw.resolution)
        gray[row] = preprocess_frame(small, raw.resolution)  # == preprocess_frame(rgb)
        raw.frames[offset + row] = gray[row]
        smalls.append(small)
        rows.append(row)
    if rows:
        idx = offset + np.array(rows)
        raw.saliency[idx] = _to_float16(itti_koch_saliency_batch(np.stack(smalls)), _SALIENCY_STEP)
    for row in rows:
        if row - 1 in gray and not raw.seg_start[offset + row]:
            flow = farneback_flow(gray[row - 1], gray[row])
            raw.flow[offset + row] = _to_float16(flow_features(flow, raw.flow_mode), _FLOW_STEP_PX)
            raw.flow_done[offset + row] = True
    return rows, errors


def _stream_trial(
    dataset: AtariHeadDataset,
    trial: AtariHeadTrial,
    labels: AtariHeadLabels,
    threads: int,
    raw: _RawArrays,
    offset: int,
    pool: ThreadPoolExecutor,
) -> np.ndarray:
    """Fill the trial's rows of `raw`; return the mask of label rows that got a frame."""
    found = np.zeros(len(labels), dtype=bool)
    pending: list[Future] = []

    def collect(future: Future) -> None:
        rows, errors = future.result()
        found[rows] = True
        for message in errors:
            dataset.errors.handle(message)

    batch: list[tuple[int, bytes]] = []
    args = (trial.frames_path, labels.frame_ids, offset, raw)
    try:
        for item in dataset.iter_frame_bytes(trial, labels):
            batch.append(item)
            if len(batch) == _DECODE_BATCH:
                pending.append(pool.submit(_decode_batch, batch, *args))
                batch = []
                while len(pending) > 2 * threads:  # bound the bytes held in flight
                    collect(pending.pop(0))
        if batch:
            pending.append(pool.submit(_decode_batch, batch, *args))
        while pending:
            collect(pending.pop(0))
    finally:
        for future in pending:
            future.cancel()
    return found


def _fill_flow(frames: np.ndarray, flow: np.ndarray, rows: np.ndarray, flow_mode: str) -> None:
    """flow[i] = flow from frames[i - 1] to frames[i], for each i in rows."""
    for i in rows:
        f = farneback_flow(frames[i - 1], frames[i])
        flow[i] = _to_float16(flow_features(f, flow_mode), _FLOW_STEP_PX)


def _segment_starts(per_trial: Sequence[AtariHeadLabels | _KeptRows]) -> np.ndarray:
    """True where stacks and flow restart: each trial's first row and each change of a known
    episode id."""
    episode = np.concatenate([lb.episode_id for lb in per_trial])
    starts = np.zeros(len(episode), dtype=bool)
    starts[_starts(per_trial)] = True
    starts[1:] |= (episode[1:] != episode[:-1]) & (episode[1:] >= 0) & (episode[:-1] >= 0)
    return starts


def _to_float16(x: np.ndarray, step: float) -> np.ndarray:
    """float16 for storage, rounded to a multiple of `step` (a power of two >= 2^-14).

    Rounding first leaves no float16 subnormals (below 6.1e-5), which numpy converts about
    30 times slower than normal values; the step is far below what the values resolve.
    """
    y = np.multiply(x, np.float32(1.0 / step), dtype=np.float32)
    np.rint(y, out=y)
    y *= np.float32(step)
    return y.astype(np.float16)


def _new(tmp: Path, name: str, shape: tuple[int, ...], dtype: Any) -> np.ndarray:
    return np.lib.format.open_memmap(tmp / f"{name}.npy", mode="w+", dtype=dtype, shape=shape)


def _build(
    dataset: AtariHeadDataset,
    trials: list[AtariHeadTrial],
    settings: AtariPreprocessSettings,
    key: str,
    tmp: Path,
) -> None:
    """Write a complete cache entry into `tmp`. One trial's labels are in memory at a time
    (a real trial's gaze samples alone are tens of MB); everything per frame goes to files."""
    t_start = time.perf_counter()
    skipped_before = dataset.skipped
    r = settings.resolution
    counts = [dataset.count_label_rows(t) for t in trials]
    n_rows = sum(counts)
    if n_rows == 0:
        raise DatasetError(f"{trials[0].label_path}: the selected trials have no label rows")

    # Pass 1, trial by trial: parse labels, stream the archive (frames, saliency and most of
    # the flow go straight into memory-mapped files, one row per label row), gaze maps.
    channels = 2 if settings.flow_mode == "dxdy" else 1
    raw = _RawArrays(
        frames=_new(tmp, "raw_frames", (n_rows, r, r), np.uint8),
        saliency=_new(tmp, "raw_saliency", (n_rows, r, r), np.float16),
        flow=_new(tmp, "raw_flow", (n_rows, channels, r, r), np.float16),
        flow_done=np.zeros(n_rows, dtype=bool),
        seg_start=np.zeros(n_rows, dtype=bool),
        resolution=r,
        flow_mode=settings.flow_mode,
    )
    raw_gaze = _new(tmp, "raw_gaze", (n_rows, r, r), np.float32)
    sigma = settings.sigma_yx()
    kept: list[np.ndarray] = []
    per_trial: list[_KeptRows] = []
    timing = {"labels": 0.0, "decode_saliency_flow": 0.0, "gaze_maps": 0.0}
    offset = 0
    with ThreadPoolExecutor(max_workers=settings.threads) as pool:
        for trial, n_counted in zip(trials, counts, strict=True):
            t0 = time.perf_counter()
            labels = dataset.read_labels(trial)
            if len(labels) > n_counted:
                raise DatasetError(f"{trial.label_path}: changed while it was being read")
            raw.seg_start[offset : offset + len(labels)] = _segment_starts([labels])
            t1 = time.perf_counter()
            found = _stream_trial(dataset, trial, labels, settings.threads, raw, offset, pool)
            rows = np.flatnonzero(found)
            t2 = time.perf_counter()
            labels = labels.take(rows)
            _write_gaze_maps(labels, raw_gaze, offset + rows, r, sigma)
            per_trial.append(_without_gaze(labels))
            kept.append(offset + rows)
            offset += n_counted
            t3 = time.perf_counter()
            timing["labels"] += t1 - t0
            timing["decode_saliency_flow"] += t2 - t1
            timing["gaze_maps"] += t3 - t2
    keep = np.concatenate(kept)
    n = len(keep)
    if n == 0:
        raise DatasetError(
            f"{trials[0].frames_path}: no frames could be read for the selected trials"
        )

    # Keep only rows with a frame (skipped or uncounted rows go), in one file per array.
    flow_done = raw.flow_done[keep]
    for name, src in (
        ("frames", raw.frames),
        ("saliency", raw.saliency),
        ("flow", raw.flow),
        ("gaze", raw_gaze),
    ):
        src.flush()
        if n == n_rows:
            del src
            os.replace(tmp / f"raw_{name}.npy", tmp / f"{name}.npy")
            continue
        dst = _new(tmp, name, (n, *src.shape[1:]), src.dtype)
        for s in range(0, n, _CHUNK):
            dst[s : s + _CHUNK] = src[keep[s : s + _CHUNK]]
        dst.flush()
        del src, dst
        (tmp / f"raw_{name}.npy").unlink()
    del raw, raw_gaze

    seg_start = _segment_starts(per_trial)
    seg_first = np.maximum.accumulate(np.where(seg_start, np.arange(n), 0))
    k = settings.frame_stack
    stack = np.arange(n)[:, None] - np.arange(k - 1, -1, -1)[None, :]
    np.save(tmp / "stack_index.npy", np.maximum(stack, seg_first[:, None]).astype(np.int32))

    # Pass 2: the flow pairs pass 1 could not do (across decode batches, or around a skipped
    # frame), from the stored frames.
    t0 = time.perf_counter()
    frames = np.load(tmp / "frames.npy", mmap_mode="r")
    flow = np.load(tmp / "flow.npy", mmap_mode="r+")
    todo = np.flatnonzero(~seg_start & ~flow_done)
    with ThreadPoolExecutor(max_workers=settings.threads) as pool:
        parts = np.array_split(todo, settings.threads)
        futures = [pool.submit(_fill_flow, frames, flow, p, settings.flow_mode) for p in parts]
        for future in futures:
            future.result()
    flow.flush()
    del frames, flow
    timing["flow_pass2"] = time.perf_counter() - t0

    def column(values: list[np.ndarray], dtype: Any) -> np.ndarray:
        return np.concatenate(values).astype(dtype)

    np.save(tmp / "has_gaze.npy", column([lb.has_gaze for lb in per_trial], bool))
    np.save(tmp / "duration_ms.npy", column([lb.duration_ms for lb in per_trial], np.float32))
    action = column([lb.action for lb in per_trial], np.int16)
    np.save(tmp / "action.npy", action)
    np.save(tmp / "valid.npy", action >= 0)
    np.save(
        tmp / "trial_id.npy",
        column(
            [np.full(len(lb), t.trial_id) for t, lb in zip(trials, per_trial, strict=True)],
            np.int32,
        ),
    )
    np.save(
        tmp / "chain_id.npy",
        column(
            [np.full(len(lb), t.chain_id) for t, lb in zip(trials, per_trial, strict=True)],
            np.int32,
        ),
    )
    np.save(tmp / "episode_id.npy", column([lb.episode_id for lb in per_trial], np.int32))
    np.save(
        tmp / "frame_id.npy", np.array([f for lb in per_trial for f in lb.frame_ids], dtype=str)
    )

    bounds = np.cumsum([0] + [len(lb) for lb in per_trial])
    timing["total"] = time.perf_counter() - t_start
    meta = {
        "version": CACHE_VERSION,
        "key": key,
        "game": dataset.game,
        "root": str(dataset.root),
        "settings": settings.key_fields(),
        "gaze_sigma_yx_px": list(sigma),
        "n_frames": int(n),
        "n_label_rows": int(n_rows),
        "skipped": int(dataset.skipped - skipped_before),
        "trials": [
            {
                "trial_id": t.trial_id,
                "chain_id": t.chain_id,
                "subject_id": t.subject_id,
                "label_path": t.label_path,
                "rows": [int(bounds[i]), int(bounds[i + 1])],
                "offscreen_gaze_dropped": int(lb.offscreen_dropped),
                "null_rows": int(lb.null_rows),
            }
            for i, (t, lb) in enumerate(zip(trials, per_trial, strict=True))
        ],
        "timing_s": timing,
    }
    # meta.json last: its presence marks a complete entry.
    (tmp / "meta.json").write_text(json.dumps(meta, indent=1))


def _write_gaze_maps(
    labels: AtariHeadLabels,
    out: np.ndarray,
    rows: np.ndarray,
    resolution: int,
    sigma_yx: tuple[float, float],
) -> None:
    """Gaze maps of `labels` (on-screen samples, 160×210 frame) into out[rows], chunked."""
    points = rescale_points(
        labels.gaze_xy, (ATARI_FRAME_WIDTH, ATARI_FRAME_HEIGHT), (resolution, resolution)
    )
    offsets = labels.gaze_offsets
    for s in range(0, len(labels), _CHUNK):
        e = min(s + _CHUNK, len(labels))
        sub = offsets[s : e + 1]
        maps = fixation_heatmaps(
            points[sub[0] : sub[-1]], sub - sub[0], resolution, resolution, sigma_yx, "sum"
        )
        out[rows[s:e]] = maps


@dataclass
class _KeptRows:
    """What the cache keeps of a trial's labels once its gaze maps are made."""

    frame_ids: list[str]
    episode_id: np.ndarray
    duration_ms: np.ndarray
    action: np.ndarray
    has_gaze: np.ndarray
    offscreen_dropped: int
    null_rows: int

    def __len__(self) -> int:
        return len(self.frame_ids)


def _without_gaze(labels: AtariHeadLabels) -> _KeptRows:
    return _KeptRows(
        frame_ids=labels.frame_ids,
        episode_id=labels.episode_id,
        duration_ms=labels.duration_ms,
        action=labels.action,
        has_gaze=np.diff(labels.gaze_offsets) > 0,
        offscreen_dropped=labels.offscreen_dropped,
        null_rows=labels.null_rows,
    )


def _starts(all_labels: Sequence[AtariHeadLabels | _KeptRows]) -> list[int]:
    return [int(s) for s in np.cumsum([0] + [len(lb) for lb in all_labels[:-1]])]


def bench_preprocess(
    n_frames: int = 600,
    game: str = "Breakout",
    threads: int = 2,
    seed: int = 0,
    repeats: int = 3,
    workdir: str | os.PathLike | None = None,
    reference: bool = True,
) -> dict[str, float]:
    """Time preprocessing of `n_frames` synthetic frames: cold builds, then a cached run.

    Writing the synthetic data is not timed. Cold = open the dataset and build the cache
    (stream archives, decode, grayscale, saliency, flow, gaze maps, write arrays), `repeats`
    times into fresh cache folders; `preprocess_cold_fps` is the best of them (the least
    disturbed by other work on a shared machine), `preprocess_cold_fps_median` the median.
    Cached = open the dataset, find the entry and read every array once; `cache_speedup` is
    the best cold time over the cached time.

    With `reference`, two figures measured in the same run put the cold rate in context:
    `flow_only_fps`, Farnebäck alone on the same frames in one thread (the largest single
    cost), and `parallel_capacity`, its speed-up with `threads` threads (about 1 when the
    other cores are busy, about `threads` when they are free).
    """
    from gazebench.gaze.data.atari_synth import write_atari_head_synth

    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    with tempfile.TemporaryDirectory(dir=workdir, prefix="gazebench-bench-") as tmp:
        root = Path(tmp) / "data"
        per_trial = max(1, math.ceil(n_frames / 2))
        write_atari_head_synth(root, game=game, trials=2, frames=per_trial, seed=seed)
        settings = AtariPreprocessSettings(threads=threads)

        def run(cache: Path) -> tuple[float, AtariHeadArrays]:
            t0 = time.perf_counter()
            with AtariHeadDataset(root, game) as ds:
                arrays = load_or_build_cache(ds, cache, settings)
                for name in _ARRAYS:
                    np.array(getattr(arrays, name), copy=True)  # read it all
            return time.perf_counter() - t0, arrays

        colds = [run(Path(tmp) / f"cache{i}") for i in range(repeats)]
        cold_s, cold = min(colds, key=lambda c: c[0])
        cached_s, cached = run(cold.path.parent)
        if any(c[1].cache_hit for c in colds) or not cached.cache_hit:
            raise RuntimeError("bench_preprocess: expected cold builds, then a cache hit")
        n = len(cold)
        result = {
            "frames": float(n),
            "threads": float(threads),
            "preprocess_cold_s": cold_s,
            "preprocess_cold_fps": n / cold_s,
            "preprocess_cold_fps_median": n / float(np.median([c[0] for c in colds])),
            "preprocess_cached_s": cached_s,
            "preprocess_cached_fps": n / cached_s,
            "cache_speedup": cold_s / cached_s,
            **{f"cold_{k}_s": float(v) for k, v in cold.meta["timing_s"].items()},
        }
        if reference:
            frames = np.array(cold.frames)
            t0 = time.perf_counter()
            farneback_flow_sequence(frames, threads=1)
            one = time.perf_counter() - t0
            t0 = time.perf_counter()
            farneback_flow_sequence(frames, threads=threads)
            many = time.perf_counter() - t0
            result["flow_only_fps"] = (n - 1) / one
            result["parallel_capacity"] = one / many
        return result
