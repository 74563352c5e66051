"""`train.device` (every trainer's): resolution, one-line errors, and the full-size config
(experiment=seed000_full) run tiny on the CPU. The GPU itself is exercised only by
scripts/device_check.sh on a machine that has one."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from gazebench import cli
from gazebench.gaze.models import FastHeatmap, to_checkpoint
from gazebench.runtime.device import resolve_device
from gazebench.runtime.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
no_cuda = pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")


def test_cpu_and_auto_resolve_here(monkeypatch):
    assert resolve_device("cpu", "train.device") == torch.device("cpu")
    assert resolve_device(None, "train.device") == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto", "train.device") == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert resolve_device("auto", "train.device") == torch.device("cuda")
    assert resolve_device("CUDA:1", "train.device") == torch.device("cuda", 1)
    with pytest.raises(ConfigError, match=r"train.device=cuda:2: only 2 CUDA device\(s\)"):
        resolve_device("cuda:2", "train.device")


def test_cuda_without_a_gpu_is_one_clear_line(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ConfigError, match="train.device=cuda: this machine has no CUDA"):
        resolve_device("cuda", "train.device")
    with pytest.raises(ConfigError, match="must be one of cpu, cuda, cuda:<index>, auto"):
        resolve_device("mps0", "train.device")


@no_cuda
def test_train_ppo_on_cuda_here_exits_2(capsys, runs_dir):
    assert cli.main(["train-ppo", "debug=tiny", "train.device=cuda"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no CUDA device" in err
    assert not runs_dir.exists() or not any(runs_dir.rglob("summary.json"))


@pytest.mark.slow  # ResNet18 at 224 px config, end to end
def test_seed000_full_runs_tiny_on_cpu(tmp_path, capsys, runs_dir, restore_argv):
    """The full-size experiment's code path (ResNet18 backbone, weighted fusion, learned gaze,
    train.device=auto), shrunk by debug=tiny to 32 px."""
    gaze_pt = tmp_path / "gaze.pt"
    torch.save(to_checkpoint(FastHeatmap(resolution=32)), gaze_pt)
    argv = [
        "train-ppo",
        "experiment=seed000_full",
        "debug=tiny",
        f"gaze.checkpoint={gaze_pt}",
        "train.total_frames=128",
    ]
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    run_dir = Path(out.strip().splitlines()[-1].removeprefix("run_dir="))
    config = (run_dir / ".hydra" / "config.yaml").read_text()
    assert "arch: resnet18" in config and "device: auto" in config
    assert "WeightedFusion" in config
    assert (run_dir / "summary.json").is_file()


@no_cuda
def test_device_check_script_refuses_without_cuda():
    env = {**os.environ, "GAZEBENCH": str(Path(sys.executable).parent / "gazebench")}
    proc = subprocess.run(
        ["bash", str(ROOT / "scripts" / "device_check.sh")],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        "device-check: this machine has no CUDA device (torch.cuda.is_available() is False)"
    )


@no_cuda
def test_eval_on_cuda_here_exits_2(capsys, runs_dir, tmp_path):
    bad = tmp_path / "some.pt"
    bad.write_bytes(b"x")
    assert cli.main(["eval", f"checkpoint={bad}", "device=cuda"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "device=cuda: this machine has no CUDA device" in err


def test_gpu_share_counts_the_union_of_device_intervals():
    """bench/gpu_share.py: the GPU's busy time is the union of its kernels' intervals (streams
    overlap), and only device-side events count."""
    from types import SimpleNamespace

    from torch.autograd import DeviceType

    from gazebench.bench.gpu_share import busy_us, device_intervals

    assert busy_us([(0, 10), (5, 12), (20, 25), (21, 22)]) == 17
    assert busy_us([]) == 0

    def ev(kind, lo, hi):
        return SimpleNamespace(device_type=kind, time_range=SimpleNamespace(start=lo, end=hi))

    events = [ev(DeviceType.CPU, 0, 100), ev(DeviceType.CUDA, 10, 20), ev(DeviceType.CUDA, 15, 30)]
    assert device_intervals(events) == [(10.0, 20.0), (15.0, 30.0)]
    assert busy_us(device_intervals(events)) == 20


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the refusal without CUDA")
def test_gpu_share_without_cuda_exits_2_with_one_line(capsys):
    from gazebench.bench.gpu_share import main

    assert main(["experiment=seed000_full"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no CUDA device" in err[0]
