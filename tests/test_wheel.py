"""The package installs: a wheel built from this checkout, installed into a fresh venv outside
the repo, runs `gazebench --help` and a tiny train-ppo from a temp dir, on the configs the wheel
carries (issue 11 §2).

No download: the wheel is built without build isolation (this venv's setuptools), and the fresh
venv borrows this venv's installed dependencies (torch and the rest) through a `.pth` line, the
way `--system-site-packages` would borrow a system install. The borrowed dir holds only an
editable-install hook for gazebench, which a `.pth` line does not run, so the only gazebench the
fresh venv can import is the wheel's.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _run(cmd, cwd, env=None, timeout=600):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, (
        f"{cmd} -> {out.returncode}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    )
    return out


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"  # a copy, so that the build's build/ and egg-info never touch the checkout
    shutil.copytree(
        REPO,
        src,
        ignore=shutil.ignore_patterns(
            ".venv", ".git", "runs", "build", "*.egg-info", "__pycache__", "docs", "tests"
        ),
    )
    dist = tmp / "dist"
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(dist),
            str(src),
        ],
        tmp,
    )
    (whl,) = dist.glob("gazebench-*.whl")
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp)
    py = venv / "bin" / "python"
    site = Path(
        subprocess.run(
            [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    )
    (site / "_borrowed_deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "-q",
            "--no-deps",
            "--no-index",
            str(whl),
        ],
        tmp,
    )
    env = {
        k: v for k, v in os.environ.items() if not k.startswith("GAZEBENCH_") and k != "PYTHONPATH"
    }
    work = tmp / "work"
    work.mkdir()
    return {"whl": whl, "venv": venv, "py": py, "env": env, "work": work, "site": site}


def test_the_wheel_carries_every_config(installed):
    names = set(zipfile.ZipFile(installed["whl"]).namelist())
    confs = sorted(p.relative_to(REPO).as_posix() for p in (REPO / "conf").rglob("*.yaml"))
    assert confs, "no configs in the checkout"
    missing = [c for c in confs if f"gazebench/{c}" not in names]
    assert not missing, f"configs the wheel leaves out: {missing}"


def test_installed_package_imports_its_own_code_and_configs(installed):
    out = _run(
        [
            str(installed["py"]),
            "-c",
            "import gazebench, gazebench.runtime.paths as p, gazebench.runtime.provenance as v\n"
            "print(gazebench.__file__); print(p.CONF_DIR); print(v.git_commit())",
        ],
        installed["work"],
        installed["env"],
    )
    pkg, conf, commit = out.stdout.strip().splitlines()
    assert Path(pkg).is_relative_to(installed["site"]), pkg
    assert Path(conf) == installed["site"] / "gazebench" / "conf", conf
    assert commit == "None"  # no checkout, so no commit of its own


def test_installed_cli_helps_and_trains_tiny_from_a_temp_dir(installed):
    gz = str(installed["venv"] / "bin" / "gazebench")
    out = _run([gz, "--help"], installed["work"], installed["env"])
    assert "train-ppo" in out.stdout
    out = _run(
        [gz, "train", "ppo", "debug=tiny", "train.progress=false"],
        installed["work"],
        installed["env"],
    )
    run_dir = Path(out.stdout.strip().splitlines()[-1].removeprefix("run_dir="))
    assert run_dir.is_relative_to(installed["work"] / "runs"), run_dir
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["frames"] > 0 and (run_dir / "checkpoints" / "latest.pt").exists()


def test_gym_make_with_the_module_prefix_needs_no_import(installed):
    """Gymnasium 1.x dropped entry-point plugins; its `module:EnvId` form imports the package."""
    code = (
        "import gymnasium as gym\n"
        "from gymnasium.utils.env_checker import check_env\n"
        "e = gym.make('gazebench:gazebench/KitchenSearch-v0', resolution=32)\n"
        "check_env(e.unwrapped); e.close(); print('ok')\n"
    )
    out = _run([str(installed["py"]), "-c", code], installed["work"], installed["env"])
    assert out.stdout.strip().endswith("ok")
