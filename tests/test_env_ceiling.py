"""bench/env_ceiling.py: the machine's ceiling for the env workers."""

from __future__ import annotations

import functools

import pytest

from gazebench.bench.env_ceiling import independent_rate, raw_rate
from gazebench.envs.factory import env_kwargs, make_single_env, reward_config
from gazebench.envs.vector import InProcessVectorEnv


def _fns(cfg, n: int) -> list:
    kwargs, reward = env_kwargs(cfg.env), reward_config(cfg.reward)
    return [functools.partial(make_single_env, kwargs, reward) for _ in range(n)]


def test_raw_rate_steps_and_resets_done_envs(tiny_cfg):
    cfg = tiny_cfg(["env.max_steps=3"])
    env = InProcessVectorEnv(_fns(cfg, 2))
    calls = {"reset": 0}
    reset = env.reset_raw

    def counting(td=None):
        calls["reset"] += 1
        return reset(td)

    env.reset_raw = counting
    rate = raw_rate(env, 0.3, seed=0)
    env.close()
    assert rate > 0
    # the full reset, then one for each time an episode of 3 steps ended
    assert calls["reset"] >= 2


def test_independent_rate_rejects_a_layout_that_does_not_divide(tiny_cfg):
    with pytest.raises(ValueError, match="must divide"):
        independent_rate(_fns(tiny_cfg(), 3), 2, 0.1, seed=0)


@pytest.mark.slow  # spawns 2 processes
def test_independent_rate_sums_its_processes(tiny_cfg):
    assert independent_rate(_fns(tiny_cfg(), 2), 2, 0.3, seed=0) > 0
