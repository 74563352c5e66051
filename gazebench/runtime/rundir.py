"""Run directories: unique by construction, removed again if the command fails on bad input."""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

from omegaconf import OmegaConf

# Directories this process reserved, so a failed command removes only what it created.
_CREATED: dict[str, str] = {}
_ENV_PREFIX = "GAZEBENCH_RUNDIR_"


def _env_key(path: str) -> str:
    return _ENV_PREFIX + re.sub(r"[^A-Za-z0-9]", "_", path)[-120:]


def unique_dir(path: str) -> str:
    """Reserve `path`, or `path-1`, `path-2`, ... so a run directory is never reused.

    Hydra may resolve the run/sweep dir more than once (and in launcher workers), so the choice
    is memoised in-process and through the environment, which child processes inherit.
    """
    if path in _CREATED:
        return _CREATED[path]
    inherited = os.environ.get(_env_key(path))
    if inherited:
        _CREATED[path] = inherited
        return inherited
    candidate, n = path, 0
    while True:
        try:
            Path(candidate).mkdir(parents=True, exist_ok=False)
            break
        except FileExistsError:
            n += 1
            candidate = f"{path}-{n}"
    _CREATED[path] = candidate
    os.environ[_env_key(path)] = candidate
    return candidate


def forget_reservations() -> None:
    """Start a new command: earlier reservations of this process are not reused by it."""
    for path in list(_CREATED):
        os.environ.pop(_env_key(path), None)
    _CREATED.clear()


def sanitize(name: str) -> str:
    """Make a value safe as one path component (e.g. `ALE/Pong-v5` -> `ALE_Pong-v5`)."""
    return re.sub(r"[^A-Za-z0-9._=-]+", "_", str(name)).strip("_") or "run"


def created_by_this_process(path: str | os.PathLike) -> bool:
    p = os.path.abspath(path)
    return any(os.path.abspath(v) == p for v in _CREATED.values())


def remove_failed_run_dir(path: str | os.PathLike) -> None:
    """Remove a run dir this process created, so bad input leaves no partial outputs."""
    if path and created_by_this_process(path) and Path(path).exists():
        shutil.rmtree(path, ignore_errors=True)
        parent = Path(path).parent
        # A sweep dir that only held this job is removed too.
        for d in (parent, parent.parent):
            if created_by_this_process(d) and d.exists() and not any(d.iterdir()):
                d.rmdir()


def register_resolvers() -> None:
    """Register gazebench's OmegaConf resolvers (idempotent)."""
    if not OmegaConf.has_resolver("gb_unique_dir"):
        OmegaConf.register_new_resolver("gb_unique_dir", unique_dir)
    if not OmegaConf.has_resolver("gb_sanitize"):
        OmegaConf.register_new_resolver("gb_sanitize", sanitize)
