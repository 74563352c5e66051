"""Is `ablate.jobs=2` (2 runs at a time, 1 torch thread each) faster than `ablate.jobs=1`
(1 run with 2 threads) on this machine? Runs the same small ablation both ways through the
CLI, alternating, and prints train frames/s of each (total train frames / ablate wall time).

    python -m gazebench.bench.ablate_jobs [--repeats 2] [--frames 3072]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def ablation_args(frames: int, resolution: int) -> list[str]:
    # 4 cells x 1 seed of a few thousand frames each, no eval, no warm-up
    return [
        "ablate",
        "ablation=fov",
        "ablation.grid={env.fov_deg:[30,60,75,90],backbone:[nature_cnn]}",
        "ablation.seeds=1",
        "ablation.eval_episodes=0",
        "ablation.compare=[]",
        "ablate.estimate=false",
        f"env.resolution={resolution}",
        "env.num_envs=2",
        "algo.rollout_steps=64",
        "algo.minibatch_size=64",
        "algo.epochs=2",
        f"train.total_frames={frames}",
        "train.progress=false",
    ]


def one(jobs: int, frames: int, resolution: int, runs: Path) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "GAZEBENCH_RUNS_DIR": str(runs)}
    cmd = [sys.executable, "-m", "gazebench.cli", *ablation_args(frames, resolution)]
    out = subprocess.run([*cmd, f"ablate.jobs={jobs}"], capture_output=True, text=True, env=env)
    if out.returncode != 0:
        raise SystemExit(f"ablate.jobs={jobs} failed: {out.stderr.strip()[-2000:]}")
    run_dir = Path(out.stdout.strip().splitlines()[-1].removeprefix("run_dir="))
    summary = json.loads((run_dir / "summary.json").read_text())
    total = sum(
        json.loads((d / "summary.json").read_text())["frames"]
        for d in run_dir.iterdir()
        if d.name.isdigit()
    )
    return {
        "jobs": jobs,
        "threads": summary["threads_per_job"],
        "wall_s": summary["wall_s"],
        "fps": total / summary["wall_s"],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--frames", type=int, default=3072)
    p.add_argument("--resolution", type=int, default=48)
    a = p.parse_args()
    from gazebench.runtime.machine import cpu_text, machine_info

    print(f"CPU: {cpu_text(machine_info())}, {os.cpu_count()} cores; load {os.getloadavg()[0]:.1f}")
    results: dict[int, list[dict]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(a.repeats):
            for jobs in (1, 2) if r % 2 == 0 else (2, 1):
                res = one(jobs, a.frames, a.resolution, Path(tmp) / "runs")
                results[jobs].append(res)
                print(
                    f"jobs={res['jobs']} x {res['threads']} threads: {res['fps']:.1f} frames/s "
                    f"({res['wall_s']:.1f} s; load {os.getloadavg()[0]:.1f})",
                    flush=True,
                )
    best = {j: max(x["fps"] for x in rs) for j, rs in results.items()}
    print(f"best of {a.repeats}: jobs=1 {best[1]:.1f}, jobs=2 {best[2]:.1f} frames/s; ")
    print(f"jobs2_vs_jobs1={best[2] / best[1]:.3f}")


if __name__ == "__main__":
    main()
