"""bench prints its ratio lines (behaviour only: timings belong in `gazebench bench`, not tests)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from gazebench import bench


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_bench_env_ppo_gaze_print_ratios(tiny_cfg, capsys):
    cfg = tiny_cfg(
        [
            "suite=all",
            "env.resolution=40",
            "env.num_envs=4",  # 2 a worker over bench.workers=2: the double-buffered contender
            "bench.repeats=1",
            "bench.seconds=0.2",
            "bench.data.frames=40",
            "bench.data.tagil_policies=[bc]",
            "bench.data.tagil.frames=40",
            "bench.data.tagil.resolution=48",
        ],
        config_name="bench",
    )
    results = bench.run(cfg)
    out = capsys.readouterr().out
    for line in (
        "env_step_vs_raw_render",
        "ppo_fps_vs_sb3",
        "ppo_fps_vs_sb3_double_buffer",
        "ppo_fraction_of_compute_limit",
        "ppo_limit_vs_sb3",
        "train_vs_bench",
        "gaze_fps_vs_none",
        "env_workers_scaling",
        "env_workers_scaling_double_buffer",
        "env_workers_scaling_workers_only",
        "env_workers_ceiling",
        "frozen_fps_vs_finetune",
        "preprocess_cold_fps",
        "cache_speedup",
    ):
        m = re.search(rf"^{line}=([0-9.]+)$", out, re.MULTILINE)
        assert m and float(m.group(1)) > 0, line
    saved = json.loads((Path(cfg.paths.output_dir) / "bench.json").read_text())
    # train_vs_bench is the real train-ppo run's recorded fps over the bench's own figure.
    train_summary = json.loads(
        (Path(cfg.paths.output_dir) / "train_ppo_run" / "summary.json").read_text()
    )
    assert saved["bench/train_vs_bench"] == train_summary["fps"] / saved["bench/gazebench_ppo_fps"]
    assert saved["bench/ppo_fps_vs_sb3"] == results["bench/ppo_fps_vs_sb3"]
    assert (
        saved["bench/gaze_fps_vs_none"]
        == results["bench/ppo_fps_weighted_learned"] / results["bench/ppo_fps_fusion_none"]
    )


def test_ppo_timing_is_of_the_steady_state(tiny_cfg, tmp_path, monkeypatch):
    """ppo_fps times `frames` after one warm-up update of the same run (one env, one model),
    not the run's start: the clock starts when the warm-up update has finished."""
    import time

    from gazebench.algos import ppo
    from gazebench.bench import suites

    cfg = tiny_cfg(["env.num_envs=2", "algo.rollout_steps=4"], config_name="bench")
    fpu = 2 * 4
    updates: list[int] = []
    real_train = ppo.train

    def slow_first_update(*args, on_update=None, **kwargs):
        def hook(state, metrics):
            updates.append(state.frames)
            if state.frames == fpu:
                time.sleep(2.0)  # a slow warm-up: outside the clock, so it must not count
            on_update(state, metrics)

        return real_train(*args, on_update=hook, **kwargs)

    monkeypatch.setattr(ppo, "train", slow_first_update)
    start = time.perf_counter()
    fps = suites.ppo_fps(cfg, 2 * fpu, tmp_path / "log")
    wall = time.perf_counter() - start
    assert updates == [fpu, 2 * fpu, 3 * fpu]  # one warm-up update, then the timed frames
    assert wall > 2.0 and fps > 2 * fpu / (wall - 2.0) * 0.99
