"""Checkpoints: atomic (temp file, fsync, rename) and loaded with clear errors."""

from __future__ import annotations

import os
import pickle
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import torch

from gazebench.runtime.errors import CheckpointError

CHECKPOINT_DIR = "checkpoints"
LATEST = "latest.pt"


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> Path:
    """Write `state` to `path` so that a crash at any moment leaves the old file or the new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(state, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def resolve_checkpoint(path: str | Path, field: str = "checkpoint") -> Path:
    """Accept a run dir or a checkpoint file; return the checkpoint file."""
    p = Path(str(path)).expanduser()
    if not p.exists():
        raise CheckpointError(f"{field}={path}: no such file or directory")
    if p.is_dir():
        for candidate in (p / CHECKPOINT_DIR / LATEST, p / LATEST):
            if candidate.is_file():
                return candidate
        raise CheckpointError(f"{field}={path}: run dir has no {CHECKPOINT_DIR}/{LATEST}")
    return p


def load_checkpoint(path: str | Path, field: str = "checkpoint", kind: str | None = None) -> dict:
    """Load a checkpoint written by save_checkpoint; a torn or foreign file is a CheckpointError."""
    p = resolve_checkpoint(path, field)
    try:
        state = torch.load(p, map_location="cpu", weights_only=False)
    except (pickle.UnpicklingError, zipfile.BadZipFile, EOFError, RuntimeError, OSError) as e:
        raise CheckpointError(f"{field}={p}: not a readable checkpoint ({type(e).__name__})") from e
    if not isinstance(state, dict) or "kind" not in state:
        raise CheckpointError(f"{field}={p}: not a gazebench checkpoint")
    if kind is not None and state["kind"] != kind:
        raise CheckpointError(
            f"{field}={p}: is a {state['kind']!r} checkpoint, but a {kind!r} one is needed"
        )
    return state
