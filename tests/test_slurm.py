"""Grids on a real Slurm cluster (issue 10 §3), run by `make test-slurm`, which brings up a
one-node cluster on this machine (scripts/slurm_local.sh) around it. A sweep through
hydra-submitit-launcher and an ablation through submitit: every cell runs as a Slurm job (its
summary.json records the job id, and sacct lists it), a cell that fails is reported with its
log and the others go on, and `report` reads both grids."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_launchers import TWO_RUNS

pytestmark = pytest.mark.slurm

ROOT = Path(__file__).resolve().parent.parent


def _cluster_up() -> bool:
    if shutil.which("sinfo") is None:
        return False
    return subprocess.run(["sinfo", "-h"], capture_output=True, timeout=30).returncode == 0


@pytest.fixture(scope="module", autouse=True)
def cluster():
    if not _cluster_up():
        if os.environ.get("GAZEBENCH_REQUIRE_SLURM"):  # make test-slurm: the cluster must be there
            pytest.fail("no Slurm cluster answers sinfo (scripts/slurm_local.sh up)")
        pytest.skip("no Slurm cluster here: make test-slurm brings one up")


def _gazebench(args: list[str], cwd: Path, runs: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GAZEBENCH_RUNS_DIR": str(runs)}
    return subprocess.run(
        [sys.executable, "-m", "gazebench.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )


def _sacct_ids() -> set[str]:
    out = subprocess.run(
        ["sacct", "-n", "-X", "-P", "-o", "JobIDRaw,State", "-S", "now-1hours"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    return {line.split("|")[0] for line in out.stdout.split() if line}


def test_a_sweep_runs_each_cell_as_a_slurm_job_and_report_reads_it(tmp_path):
    runs = tmp_path / "runs"
    args = ["sweep", "debug=tiny", "seed=0,1", "hydra/launcher=submitit_slurm"]
    p = _gazebench([*args, "hydra.launcher.timeout_min=10"], tmp_path, runs)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    (sweep,) = (runs / "train-ppo" / "multirun").iterdir()
    ids = []
    for cell in ("0", "1"):
        machine = json.loads((sweep / cell / "summary.json").read_text())["machine"]
        assert machine["slurm_job_id"], f"cell {cell} did not run as a Slurm job"
        ids.append(machine["slurm_job_id"])
    assert len(set(ids)) == 2
    assert set(ids) <= _sacct_ids()
    rep = _gazebench(["report", f"dir={sweep}"], tmp_path, runs)
    assert rep.returncode == 0, rep.stderr[-2000:]
    assert "seed=0" in rep.stdout and "seed=1" in rep.stdout


def test_an_ablation_runs_as_slurm_jobs_reports_a_failed_cell_and_resumes_it(tmp_path):
    """Run 1's job is cancelled on the cluster (as a preemption or a node failure would end
    it): the ablation reports it failed with its Slurm log, keeps run 0, and a resume reruns
    only run 1, again as a Slurm job."""
    import re

    runs = tmp_path / "runs"
    args = [*TWO_RUNS, "launcher=slurm", "ablate.jobs=2", "ablate.slurm.timeout_min=10"]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GAZEBENCH_RUNS_DIR": str(runs)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "gazebench.cli", *args],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines = []
    for line in proc.stdout:
        lines.append(line)
        m = re.search(r"run 1 is slurm job (\d+)", line)
        if m:
            subprocess.run(["scancel", m.group(1)], check=True, timeout=60)
    assert proc.wait(timeout=900) != 0
    out = "".join(lines)
    assert re.search(r"run 1 failed: .*\(log: .*\.submitit/.*\.err\)", out), out[-3000:]
    (ablate_dir,) = (runs / "ablate").iterdir()
    machine = json.loads((ablate_dir / "0" / "summary.json").read_text())["machine"]
    assert machine["slurm_job_id"]
    assert (ablate_dir / "0" / "eval" / "summary.json").is_file()

    p = _gazebench(["ablate", f"resume={ablate_dir}"], tmp_path, runs)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "1 of 2 runs finished, 1 to run" in p.stdout
    for run in ("0", "1"):
        machine = json.loads((ablate_dir / run / "summary.json").read_text())["machine"]
        assert machine["slurm_job_id"]
    assert {
        json.loads((ablate_dir / r / "summary.json").read_text())["machine"]["slurm_job_id"]
        for r in ("0", "1")
    } <= _sacct_ids()
    rep = _gazebench(["report", f"dir={ablate_dir}"], tmp_path, runs)
    assert rep.returncode == 0 and "env.fov_deg" in rep.stdout, rep.stderr[-2000:]
