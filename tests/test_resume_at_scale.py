"""R1 at scale (issue 11 §3): each trainer, as a real process, is SIGKILLed at 10 seeded random
points in a row (each kill lands a random time after the newest checkpoint, mid-update or
mid-epoch), resumed every time from the run dir it died in, and the run that finally finishes
equals an uninterrupted one bitwise: weights and every logged metric but wall-clock times."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from gazebench.runtime.checkpoint import load_checkpoint

pytestmark = pytest.mark.slow  # ~35 processes; a few minutes on 2 cores

KILLS = 10
EXE = str(Path(sys.executable).parent / "gazebench")


@dataclass(frozen=True)
class Trainer:
    command: str
    overrides: tuple[str, ...]
    checkpoints: str  # glob of its checkpoints under the run dir (keep_checkpoints=3 of them)
    result: str  # the file whose weights are the run's result
    weights_key: str

    def weights(self, run_dir: Path) -> dict[str, torch.Tensor]:
        return load_checkpoint(run_dir / self.result)[self.weights_key]


TRAINERS = {
    "train-ppo": Trainer(
        "train-ppo",
        ("train.total_frames=3072", "train.checkpoint_every_updates=1"),  # 48 updates
        "checkpoints/update_*.pt",
        "checkpoints/latest.pt",
        "model",
    ),
    "train-gaze": Trainer(
        "train-gaze",
        ("gaze_train.epochs=40", "gaze_train.hflip=true", "train.tensorboard=false"),
        "checkpoints/epoch_*.pt",
        "gaze.pt",
        "state_dict",
    ),
    "train-tagil": Trainer(
        "train-tagil",
        ("bc.epochs=40", "bc.patience=null", "train.tensorboard=false"),
        "checkpoints/epoch_*.pt",
        "policy.pt",
        "model",
    ),
}


def _start(trainer: Trainer, env: dict, name: str, resume: Path | None) -> subprocess.Popen:
    """The trainer in a subprocess, its output in files beside the runs: a pipe nobody reads
    while the test polls for checkpoints would fill and stall it."""
    args = [EXE, trainer.command, "debug=tiny", *trainer.overrides, f"name={name}"]
    if resume is not None:
        args.append(f"resume={resume}")
    logs = Path(env["GAZEBENCH_RUNS_DIR"]).parent / "logs"
    logs.mkdir(exist_ok=True)
    with open(logs / f"{name}.out", "wb") as out, open(logs / f"{name}.err", "wb") as err:
        proc = subprocess.Popen(args, env=env, stdout=out, stderr=err)
    proc.err_path = logs / f"{name}.err"
    return proc


def _err(proc: subprocess.Popen) -> str:
    return proc.err_path.read_text(errors="replace")[-2000:]


def _run_dir(runs: Path, trainer: Trainer, name: str) -> Path | None:
    found = sorted((runs / trainer.command).glob(f"*_{name}"))
    return found[-1] if found else None


def _rows(run_dir: Path) -> list[dict]:
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]


@pytest.mark.parametrize("command", sorted(TRAINERS))
def test_ten_kills_at_random_points_then_the_run_equals_an_uninterrupted_one(tmp_path, command):
    trainer = TRAINERS[command]
    runs = tmp_path / "runs"
    env = {**os.environ, "GAZEBENCH_RUNS_DIR": str(runs)}
    ref = _start(trainer, env, "ref", None)
    ref.wait(timeout=600)
    assert ref.returncode == 0, _err(ref)
    ref_dir = _run_dir(runs, trainer, "ref")

    rng = random.Random(f"R1 {command}")  # the kill points: seeded
    resume, kills, final = None, 0, None
    for k in range(KILLS + 1):
        name = f"round{k}"
        proc = _start(trainer, env, name, resume)
        if k == KILLS:  # the last one runs to the end
            proc.wait(timeout=600)
            assert proc.returncode == 0, _err(proc)
            final = _run_dir(runs, trainer, name)
            break
        # kill a random time after this process wrote 1 to 3 checkpoints of its own
        wanted = rng.randint(1, 3)
        deadline = time.time() + 300
        run_dir = None
        while time.time() < deadline and proc.poll() is None:
            run_dir = _run_dir(runs, trainer, name)
            if run_dir is not None and len(list(run_dir.glob(trainer.checkpoints))) >= wanted:
                break
            time.sleep(0.005)
        time.sleep(rng.uniform(0.0, 0.05))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        run_dir = _run_dir(runs, trainer, name)  # it may have appeared since the last look
        assert run_dir is not None, (
            f"{name} wrote no run dir (exit {proc.returncode}): {_err(proc)}"
        )
        if proc.returncode == 0 or (run_dir / "summary.json").exists():
            final = run_dir  # it finished before the kill: nothing left to interrupt
            break
        kills += 1
        assert run_dir is not None and list(run_dir.glob(trainer.checkpoints)), name
        assert not (run_dir / "summary.json").exists()
        resume = run_dir
    assert kills == KILLS, f"only {kills} kills landed before the run finished"
    a, b = trainer.weights(ref_dir), trainer.weights(final)
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert _rows(final) == _rows(ref_dir)
