"""PPO learns: on an easy layout (start next to the target) it clearly beats a random policy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from gazebench.algos.evaluation import evaluate
from gazebench.envs.factory import env_kwargs, make_single_env, reward_config
from gazebench.models.factory import make_actor_critic
from gazebench.runtime.checkpoint import load_checkpoint
from gazebench.tasks import train_ppo

EASY = [
    "env.layout_seed=7",
    "env.start_max_geodesic_m=0.6",  # one or two moves from a cell where the target counts as found
    "env.max_steps=10",
    "env.num_envs=4",
    "algo.rollout_steps=64",
    "algo.minibatch_size=64",
    "algo.epochs=4",
    "algo.lr.start=1e-3",
    "train.total_frames=4096",
]


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_ppo_beats_random_on_an_easy_layout(tiny_cfg):
    cfg = tiny_cfg(EASY)
    train_ppo.run(cfg)
    state = load_checkpoint(Path(cfg.paths.output_dir) / "checkpoints" / "latest.pt")
    ac = make_actor_critic(cfg, state["n_actions"])
    ac.modules().load_state_dict(state["model"])
    envs = [make_single_env(env_kwargs(cfg.env), reward_config(cfg.reward)) for _ in range(4)]

    ac.rollout_mode()

    def greedy(obs, *_):
        return ac.act(obs, greedy=True)

    rng = np.random.default_rng(0)

    def random_policy(obs, *_):
        return torch.from_numpy(rng.integers(0, state["n_actions"], obs.batch_size[0]))

    trained = evaluate(envs, greedy, 60, seed=123).summary()["eval/success_rate"]
    baseline = evaluate(envs, random_policy, 60, seed=123).summary()["eval/success_rate"]
    assert baseline < 0.3
    assert trained >= baseline + 0.25, (trained, baseline)
