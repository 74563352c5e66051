"""eval's floor and ceiling: policy=random, policy=greedy_oracle, baselines=true; the video."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import pytest
import torch

from gazebench import cli
from gazebench.envs.kitchen import make_kitchen_env
from gazebench.envs.kitchen.oracle import GreedyOracle
from gazebench.envs.kitchen.preview import top_down_map
from gazebench.tasks import evaluate, train_ppo

torch.set_num_threads(1)
LONG = ["env.max_steps=200", "threads=1"]  # debug=tiny's 40 steps are too few to cross a kitchen


def eval_cfg(tiny_cfg, overrides: list[str], sub: str):
    return tiny_cfg([*overrides, "threads=1"], sub=sub, config_name="eval")


def read_json(cfg, name: str) -> dict:
    return json.loads((Path(cfg.paths.output_dir) / name).read_text())


def draws(episodes: list[dict]) -> list[tuple[float, float]]:
    return [(e["layout_seed"], e["shortest_path_m"]) for e in episodes]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    from conftest import make_cfg

    out = tmp_path_factory.mktemp("ppo") / "run"
    train_ppo.run(make_cfg("train_ppo", ["debug=tiny", "train.total_frames=128"], out))
    return out


def test_oracle_succeeds_and_random_does_not_on_the_same_test_episodes(tiny_cfg):
    oracle_cfg = eval_cfg(tiny_cfg, ["policy=greedy_oracle", "episodes=10", *LONG], "oracle")
    random_cfg = eval_cfg(tiny_cfg, ["policy=random", "episodes=10", *LONG], "random")
    oracle = evaluate.run(oracle_cfg)
    floor = evaluate.run(random_cfg)
    assert oracle["eval/success_rate"] >= 0.9, oracle
    assert oracle["eval/spl"] >= 0.8, oracle
    assert oracle["eval/success_rate"] >= floor["eval/success_rate"] + 0.3, (oracle, floor)
    a, b = read_json(oracle_cfg, "eval.json"), read_json(random_cfg, "eval.json")
    assert a["policy"] == "greedy_oracle" and b["policy"] == "random" and a["checkpoint"] is None
    assert draws(a["episodes"]) == draws(b["episodes"])  # the same layouts and starts
    assert len({e["layout_seed"] for e in a["episodes"]}) > 1
    assert all(e["layout_seed"] >= 2**30 for e in a["episodes"])  # the test split


def test_random_policy_is_seeded(tiny_cfg):
    cfgs = [
        eval_cfg(tiny_cfg, ["policy=random", f"seed={s}"], f"r{k}") for k, s in enumerate((0, 0, 1))
    ]
    for cfg in cfgs:
        evaluate.run(cfg)
    runs = [read_json(cfg, "eval.json")["episodes"] for cfg in cfgs]
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


@pytest.mark.parametrize(
    "env_args", [{"actions": "seed7"}, {"stop_action": True}], ids=["seed7", "stop"]
)
def test_oracle_works_with_other_action_sets(env_args):
    env = make_kitchen_env(resolution=32, split="test", **env_args)
    oracle = GreedyOracle(env)
    successes = 0
    try:
        _, info = env.reset(seed=3)
        for episode in range(4):
            if episode:
                _, info = env.reset()
            for _ in range(env.max_steps):
                _, _, term, trunc, info = env.step(oracle.act(info))
                if term or trunc:
                    break
            successes += info["success"]
    finally:
        env.close()
    assert successes >= 3


def test_baselines_side_by_side_on_the_episodes_of_the_trained_policy(tiny_cfg, checkpoint, capsys):
    cfg = eval_cfg(tiny_cfg, [f"checkpoint={checkpoint}", "baselines=true"], "eval")
    metrics = evaluate.run(cfg)
    for prefix in ("eval", "eval_random", "eval_oracle"):
        for key in ("success_rate", "spl", "soft_spl", "episode_length", "coverage"):
            assert 0.0 <= metrics[f"{prefix}/{key}"] <= 40.0, (prefix, key)
    ratio = metrics["eval/success_vs_random"]
    if metrics["eval_random/success_rate"] > 0:
        assert ratio == pytest.approx(
            metrics["eval/success_rate"] / metrics["eval_random/success_rate"]
        )
    else:
        assert math.isnan(ratio)
    assert metrics["eval_oracle/success_rate"] > metrics["eval_random/success_rate"]

    out = read_json(cfg, "eval.json")
    assert out["checkpoint"] == str(checkpoint) and out["split"] == "test"
    assert out["policy"] == "trained" and len(out["episodes"]) == 3
    assert out["metrics"]["eval_oracle/spl"] == metrics["eval_oracle/spl"]
    trained = draws(out["episodes"])
    assert draws(out["baselines"]["random"]["episodes"]) == trained
    assert draws(out["baselines"]["greedy_oracle"]["episodes"]) == trained
    summary = read_json(cfg, "summary.json")
    assert summary["metrics"]["eval_random/success_rate"] == metrics["eval_random/success_rate"]

    table = capsys.readouterr().out
    header = next(line for line in table.splitlines() if "measure" in line)
    assert header.index("trained") < header.index("random") < header.index("oracle")
    for row in ("success_rate", "spl", "soft_spl", "episode length", "coverage", "collisions"):
        assert row in table

    # policy=random without a checkpoint: the env of conf/env/kitchen.yaml, the same episodes.
    alone = eval_cfg(tiny_cfg, ["policy=random"], "alone")
    evaluate.run(alone)
    assert draws(read_json(alone, "eval.json")["episodes"]) == trained


def test_video_of_layouts_of_different_sizes_has_one_frame_size(tiny_cfg):
    cfg = eval_cfg(
        tiny_cfg,
        ["policy=random", "episodes=2", "num_envs=1", "env.max_steps=6", "video=true"],
        "video",
    )
    evaluate.run(cfg)
    episodes = read_json(cfg, "eval.json")["episodes"]
    shapes = []
    for e in episodes:
        env = make_kitchen_env(resolution=32, split="test", layout_seed=int(e["layout_seed"]))
        env.reset(seed=0)
        shapes.append(top_down_map(env).shape)
        env.close()
    assert shapes[0] != shapes[1], "pick two layouts whose maps differ in size"
    reader = imageio.get_reader(str(Path(cfg.paths.output_dir) / "eval.mp4"))
    frames = [f.shape for f in reader]
    reader.close()
    assert len(frames) == sum(int(e["length"]) for e in episodes)
    assert set(frames) == {(256, 512, 3)}


def test_unknown_policy_exits_2_with_one_line_listing_the_policies(tmp_path):
    exe = Path(sys.executable).parent / "gazebench"
    env = {**os.environ, "GAZEBENCH_RUNS_DIR": str(tmp_path / "runs")}
    out = subprocess.run(
        [str(exe), "eval", "policy=foo"], capture_output=True, text=True, timeout=600, env=env
    )
    assert out.returncode == 2
    err = out.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert "policy='foo'" in err and "trained, random, greedy_oracle" in err, err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["eval", "policy=random", "checkpoint=runs/x"], "checkpoint=runs/x: policy=random"),
        (["eval", "policy=greedy_oracle", "baselines=true"], "baselines=true"),
        (["eval", "policy=actor_critic"], "trained, random, greedy_oracle"),
        (["train-ppo", "policy=random"], "choose one of: actor_critic"),
    ],
)
def test_policy_options_are_per_command(argv, needle, capsys, runs_dir):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not runs_dir.exists()
