"""Checkpoints: atomic (temp file, fsync, rename) and loaded with clear errors."""

from __future__ import annotations

import copy
import functools
import os
import pickle
import shutil
import tempfile
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from gazebench.runtime.errors import CheckpointError, CheckpointWriteError, ConfigError
from gazebench.runtime.metrics_log import copy_metrics_until

CHECKPOINT_DIR = "checkpoints"
LATEST = "latest.pt"


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write `state` to `path` so that a crash at any moment leaves the old file or the new one.

    A write that fails (a full disk: ENOSPC, a read-only or vanished dir) removes its temp file,
    leaves whatever `path` held before, and raises CheckpointWriteError, which stops the run
    cleanly with the run dir and its previous checkpoints kept.
    """
    path = Path(path)
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        tmp = None
        dir_fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError as e:
        raise CheckpointWriteError(
            f"writing the checkpoint {path} failed: {e.strerror or e}; "
            "the checkpoints written before it are unchanged"
        ) from e
    finally:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
    return path


def _step(path: Path) -> int:
    """The number in a numbered checkpoint's name (`epoch_007.pt` -> 7); -1 for any other."""
    digits = path.stem.rsplit("_", 1)[-1]
    return int(digits) if digits.isdigit() else -1


def numbered_checkpoints(ckpt_dir: str | Path, pattern: str = "*_*.pt") -> list[Path]:
    """The numbered checkpoints in `ckpt_dir`, oldest first by their number (not by name:
    `epoch_1000.pt` comes after `epoch_999.pt`)."""
    found = [p for p in Path(ckpt_dir).glob(pattern) if p.is_file() and _step(p) >= 0]
    return sorted(found, key=lambda p: (_step(p), p.name))


def newest_checkpoint(run_dir: str | Path) -> Path | None:
    """A run dir's newest complete checkpoint: the highest-numbered one in checkpoints/, else
    its latest.pt. Each numbered file appears whole (written to a temp file, then renamed), and
    latest.pt is pointed at it just after, so a kill between the two leaves latest.pt on the one
    before it, or missing for a run's first checkpoint; the numbered file is the newer truth."""
    run_dir = Path(run_dir)
    numbered = numbered_checkpoints(run_dir / CHECKPOINT_DIR)
    if numbered:
        return numbered[-1]
    for candidate in (run_dir / CHECKPOINT_DIR / LATEST, run_dir / LATEST):
        if candidate.is_file():
            return candidate
    return None


def resolve_checkpoint(path: str | Path, field: str = "checkpoint") -> Path:
    """Accept a run dir (its newest checkpoint) or a checkpoint file; return the file."""
    p = Path(str(path)).expanduser()
    if not p.exists():
        raise CheckpointError(f"{field}={path}: no such file or directory")
    if p.is_dir():
        found = newest_checkpoint(p)
        if found is None:
            raise CheckpointError(f"{field}={path}: run dir has no {CHECKPOINT_DIR}/{LATEST}")
        return found
    return p


def load_checkpoint(path: str | Path, field: str = "checkpoint", kind: str | None = None) -> dict:
    """Load a checkpoint written by save_checkpoint; a torn or foreign file is a CheckpointError."""
    p = resolve_checkpoint(path, field)
    try:
        with torch.serialization.safe_globals(list(safe_globals())):
            state = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        # torch.save has written zip archives since torch 1.6, gazebench's always: other bytes
        # (random, truncated past the header) reach the legacy unpickler, which says "weights only"
        if "Weights only load failed" not in str(e) or not zipfile.is_zipfile(p):
            raise CheckpointError(
                f"{field}={p}: not a readable checkpoint (UnpicklingError)"
            ) from e
        found = _unsafe_globals(p)
        raise CheckpointError(
            f"{field}={p}: holds pickled objects that gazebench does not load"
            + (f" ({', '.join(found[:3])})" if found else "")
            + "; checkpoints are read with torch.load(weights_only=True), which builds only "
            "tensors, numpy arrays and plain data (a checkpoint from an older gazebench holds "
            "its state as objects: rerun it)"
        ) from e
    except (zipfile.BadZipFile, EOFError, RuntimeError, OSError) as e:
        raise CheckpointError(f"{field}={p}: not a readable checkpoint ({type(e).__name__})") from e
    if not isinstance(state, dict) or "kind" not in state:
        raise CheckpointError(f"{field}={p}: not a gazebench checkpoint")
    if kind is not None and state["kind"] != kind:
        raise CheckpointError(
            f"{field}={p}: is a {state['kind']!r} checkpoint, but a {kind!r} one is needed"
        )
    return state


@functools.cache
def safe_globals() -> tuple:
    """What weights_only loading may build beyond torch's own: numpy arrays (RNG states, env
    state). Everything else a gazebench checkpoint holds is tensors and plain data."""
    import numpy as np

    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # numpy < 2
        from numpy.core.multiarray import _reconstruct
    dtypes = {type(np.dtype(t)) for t in set(np.sctypeDict.values())}
    return (np.ndarray, np.dtype, _reconstruct, *dtypes)


def _unsafe_globals(path: Path) -> list[str]:
    allowed = {f"{g.__module__}.{g.__qualname__}" for g in safe_globals()}
    try:
        names = torch.serialization.get_unsafe_globals_in_checkpoint(path)
    except Exception:  # the names are a courtesy; the refusal stands without them
        return []
    return [g for g in names if g not in allowed]


def point_latest(path: Path) -> None:
    """latest.pt is a hard link to the newest checkpoint, swapped in atomically."""
    tmp = path.parent / f".{LATEST}.tmp"
    tmp.unlink(missing_ok=True)
    try:
        try:
            os.link(path, tmp)
        except OSError:
            shutil.copy2(path, tmp)
        os.replace(tmp, path.parent / LATEST)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise CheckpointWriteError(
            f"pointing {path.parent / LATEST} at {path.name} failed: {e.strerror or e}; "
            f"{path} itself is complete"
        ) from e


def prune_checkpoints(ckpt_dir: Path, pattern: str, keep: int) -> None:
    """Keep the newest `keep` numbered checkpoints matching `pattern` (e.g. `update_*.pt`)."""
    for old in numbered_checkpoints(ckpt_dir, pattern)[:-keep]:
        old.unlink(missing_ok=True)


def config_for_resume(cfg: DictConfig) -> dict:
    """The config a checkpoint records, unresolved, without the machine-specific `paths`."""
    data = OmegaConf.to_container(cfg, resolve=False)
    data.pop("paths", None)
    return data


def config_differences(
    saved: dict, current: dict, free_keys: Sequence[str], prefix: str = ""
) -> list[str]:
    """Dotted keys whose values differ, ignoring `free_keys` (and everything below them)."""
    diffs = []
    for key in sorted(set(saved) | set(current)):
        dotted = f"{prefix}{key}"
        if any(dotted == k or dotted.startswith(k + ".") for k in free_keys):
            continue
        a, b = saved.get(key), current.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            diffs += config_differences(a, b, free_keys, dotted + ".")
        elif a != b:
            diffs.append(f"{dotted}: {a!r} -> {b!r}")
    return diffs


def with_added_keys(saved: dict, added: Mapping[str, Any], current: dict) -> dict:
    """`saved` with each dotted key of `added` set to its value where `saved` lacks it, has its
    parent (a run without the whole group stays different) and `current` has it."""
    out = copy.deepcopy(saved)
    for dotted, value in added.items():
        *parents, leaf = dotted.split(".")
        node, now = out, current
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
            now = now.get(part) if isinstance(now, dict) else None
        if isinstance(node, dict) and leaf not in node and isinstance(now, dict) and leaf in now:
            node[leaf] = value
    return out


def check_resume_config(
    resume_arg: Any, saved: dict, cfg: DictConfig, free_keys: Sequence[str]
) -> None:
    """`resume=` must point at a run of the same config, but for `free_keys`."""
    diffs = config_differences(saved, config_for_resume(cfg), free_keys)
    if diffs:
        raise ConfigError(
            f"resume={resume_arg}: that run had a different config ({'; '.join(diffs[:3])})"
        )


class Checkpointer:
    """One trainer's checkpoints, done the same way for train-ppo, train-gaze and train-tagil:
    `load_resume` (the checkpoint `resume=` names, with its config checked against the run's),
    `copy_metrics` (the resumed run's log up to where it stopped) and `save` (an atomic write,
    `latest.pt` pointed at it, the oldest pruned beyond `keep`)."""

    def __init__(self, run_dir: str | Path, name: str, keep: int):
        """`name`: the numbered file name, e.g. `update_{:06d}.pt`."""
        self.dir = Path(run_dir) / CHECKPOINT_DIR
        self.name, self.keep = name, int(keep)
        self.pattern = name.split("{", 1)[0] + "*" + Path(name).suffix

    @staticmethod
    def load_resume(
        cfg: DictConfig,
        free_keys: Sequence[str],
        kind: str | None = None,
        config_key: str = "config",
        what: str = "a checkpoint of this command",
        renamed: Mapping[str, str] | None = None,
        added: Mapping[str, Any] | None = None,
    ) -> dict | None:
        """The checkpoint `cfg.resume` names (a run dir: its latest.pt), or None without one.
        Its recorded config (`config_key`) must match `cfg` but for `free_keys`; `renamed`
        ({old: new} top-level groups) reads a run made before a group was renamed; `added`
        ({dotted key: value}) gives a key that a run made before it existed did not record
        the value it then had in effect."""
        if not cfg.get("resume"):
            return None
        state = load_checkpoint(cfg.resume, field="resume", kind=kind)
        if config_key not in state:
            raise CheckpointError(f"resume={cfg.resume}: not {what}")
        saved = state[config_key]
        if renamed and isinstance(saved, dict):
            new = {k: n for k, n in renamed.items() if k in saved and n not in saved}
            saved = {new.get(k, k): v for k, v in saved.items()}
        if added and isinstance(saved, dict):
            saved = with_added_keys(saved, added, config_for_resume(cfg))
        check_resume_config(cfg.resume, saved, cfg, free_keys)
        return state

    @staticmethod
    def copy_metrics(state: dict, run_dir: str | Path, step: int) -> None:
        """The resumed run's metrics.jsonl rows up to `step` into this run's."""
        src = Path(state["run_dir"]) / "metrics.jsonl"
        copy_metrics_until(src, Path(run_dir) / "metrics.jsonl", step)

    def save(self, step: int, payload: dict[str, Any]) -> Path:
        path = save_checkpoint(self.dir / self.name.format(step), payload)
        point_latest(path)
        prune_checkpoints(self.dir, self.pattern, self.keep)
        return path
