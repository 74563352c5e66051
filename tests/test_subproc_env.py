"""Worker processes change where envs step, not what they produce."""

from __future__ import annotations

import pytest
import torch

from gazebench.envs.factory import make_vector_env


def _rollout(env, actions):
    td = env.reset()
    out = []
    for a in actions:
        td["action"] = a
        step, td = env.step_and_maybe_reset(td)
        out.append(step["next"].select("pixels", "reward", "done", "episode_return").clone())
    return out


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_workers_match_in_process_envs_and_resume_state(tiny_cfg):
    cfg = tiny_cfg(["env.num_envs=4", "env.max_steps=6"])
    torch.manual_seed(0)
    actions = [torch.randint(0, 8, (4,)) for _ in range(10)]
    single = make_vector_env(cfg.env, cfg.reward, seed=3)
    ref = _rollout(single, actions)
    cfg.env.workers = 2
    multi = make_vector_env(cfg.env, cfg.reward, seed=3)
    got = _rollout(multi, actions)
    for a, b in zip(ref, got, strict=True):
        assert (a == b).all()
    # get_state/load_state round-trips across processes: continuing gives the same steps.
    state = multi.get_state()
    more = [torch.randint(0, 8, (4,)) for _ in range(5)]
    td = multi._step_buf.clone()
    cont = []
    for a in more:
        td["action"] = a
        cont.append(multi.step(td)["next"]["pixels"].clone())
    multi.load_state(state)
    multi.reset()
    again = []
    for a in more:
        td["action"] = a
        again.append(multi.step(td)["next"]["pixels"].clone())
    assert all(torch.equal(x, y) for x, y in zip(cont, again, strict=True))
    single.close()
    multi.close()


def test_env_states_merge_and_split_by_rows():
    """A pool's state is one InProcessVectorEnv state in row order; the legacy per-worker
    form of older checkpoints reads as the same rows."""
    import numpy as np

    from gazebench.envs.vector import as_row_state, merge_states, take_rows

    def state(rows):
        return {
            "envs": [f"env{i}" for i in rows],
            "trackers": [{"i": i} for i in rows],
            "seeds": list(rows),
            "last_obs": np.stack([np.full((2, 2, 3), i, np.uint8) for i in rows]),
            "last_info": [{"row": i} for i in rows],
        }

    whole = merge_states([state(range(0, 2)), state(range(2, 6))])
    assert whole["seeds"] == [0, 1, 2, 3, 4, 5]
    assert whole["last_obs"][:, 0, 0, 0].tolist() == [0, 1, 2, 3, 4, 5]
    part = take_rows(whole, slice(3, 5))
    assert part["envs"] == ["env3", "env4"] and part["last_info"] == [{"row": 3}, {"row": 4}]
    assert part["last_obs"][:, 0, 0, 0].tolist() == [3, 4]
    legacy = {"workers": [state(range(0, 3)), state(range(3, 6))]}
    assert as_row_state(legacy)["seeds"] == whole["seeds"]
    assert as_row_state(whole) is whole


class _Greedy(torch.nn.Module):
    """A deterministic policy of the pixels, so two collectors must see the same steps."""

    def forward(self, pixels):
        a = (pixels.float().mean(dim=(-1, -2, -3)) * 1000).long() % 7
        return a, torch.zeros(a.shape), torch.zeros(a.shape[0], 1)


@pytest.mark.slow  # env worker processes (spawn)
@pytest.mark.parametrize("workers", [1, 2])
def test_double_buffered_rollouts_equal_lock_step_ones_and_states_cross_layouts(tiny_cfg, workers):
    """PipelinedCollector over a double-buffered pool gives the batches (every key, episode
    ends and resets included) of TorchRL's Collector over the in-process envs, for a policy
    that does not sample; and an in-process state loads into the pool and continues the same."""
    from tensordict.nn import TensorDictModule

    from gazebench.algos.pipeline import PipelinedCollector
    from gazebench.algos.ppo import make_collector
    from gazebench.algos.ppo_env import make_ppo_env

    policy = TensorDictModule(
        _Greedy(), in_keys=["pixels"], out_keys=["action", "action_log_prob", "state_value"]
    )
    cfg = tiny_cfg(
        [
            "env.num_envs=4",
            "env.max_steps=6",
            "gaze=saliency",
            "fusion=weighted",
            "reward.gaze_scale=0.05",
        ]
    )
    single = make_ppo_env(cfg, seed=3)
    cfg.env.workers, cfg.env.double_buffer = workers, True
    pooled = make_ppo_env(cfg, seed=3)
    ref = make_collector(single, policy, 4 * 10, memory=False)
    got = make_collector(pooled, policy, 4 * 10, memory=False)
    assert isinstance(got, PipelinedCollector) and not isinstance(ref, PipelinedCollector)
    a, b = iter(ref), iter(got)
    for _ in range(3):  # 30 steps: episodes of 6 steps end and reset inside rollouts
        x, y = next(a), next(b)
        assert set(x.keys(True, True)) == set(y.keys(True, True))
        assert x["next", "done"].any()
        for key in x.keys(True, True):
            if key in ("gaze", ("next", "gaze")):
                # the saliency maps of 2 envs at a time round to uint8 a step apart in rare
                # pixels (float sums over another batch), the rewards they give do not differ
                assert (x[key].int() - y[key].int()).abs().max() <= 1, key
            else:
                assert torch.equal(x[key], y[key]), key
    # the in-process envs' state, loaded into the pool, continues as the in-process envs do
    state = single.get_state()
    ref_next = next(a)
    got.shutdown(close_env=False)
    pooled.load_state(state)
    again = make_collector(pooled, policy, 4 * 10, memory=False)
    assert torch.equal(next(iter(again))["next", "pixels"], ref_next["next", "pixels"])
    ref.shutdown()
    again.shutdown()
