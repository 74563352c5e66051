"""Test helpers: compose tiny configs in-process, as lightning-hydra-template does."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import DictConfig, open_dict  # noqa: E402

import gazebench  # noqa: E402,F401
from gazebench.runtime.rundir import register_resolvers  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
CONF = ROOT / "conf"


def make_cfg(config_name: str, overrides: list[str], out_dir: Path) -> DictConfig:
    register_resolvers()
    with initialize_config_dir(str(CONF), version_base="1.3"):
        cfg = compose(config_name, overrides=overrides)
    with open_dict(cfg):
        cfg.paths.output_dir = str(out_dir)
        # Caches and `auto` look-ups stay inside the test's tmp dir, never the repo's runs/.
        cfg.paths.runs_dir = str(Path(out_dir).parent / "runs")
    return cfg


def load_script(name: str):
    """scripts/<name>.py as a module (registered in sys.modules: dataclasses look it up)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def tiny_cfg(tmp_path):
    def _make(overrides: list[str] | None = None, sub: str = "run", config_name: str = "train_ppo"):
        return make_cfg(config_name, ["debug=tiny", *(overrides or [])], tmp_path / sub)

    return _make


@pytest.fixture
def runs_dir(tmp_path, monkeypatch):
    """Point run dirs of CLI invocations at a tmp dir."""
    d = tmp_path / "runs"
    monkeypatch.setenv("GAZEBENCH_RUNS_DIR", str(d))
    return d


@pytest.fixture
def restore_argv():
    saved = list(sys.argv)
    yield
    sys.argv[:] = saved


@pytest.fixture(autouse=True)
def _restore_logging_handlers():
    """An in-process CLI run configures logging (Hydra's job logging), and its console handler
    holds the stream pytest's capture gave that test; a later test's log line would then hit a
    closed stream ("--- Logging error ---"). Each test leaves the root logger as it found it."""
    import logging

    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    yield
    for h in root.handlers[:]:
        if h not in handlers:
            root.removeHandler(h)
            h.close()
    for h in handlers:
        if h not in root.handlers:
            root.addHandler(h)
    root.setLevel(level)
