"""Worker processes change where envs step, not what they produce."""

from __future__ import annotations

import os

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
    """A deterministic policy of the pixels, so two collectors must see the same steps. It
    records the torch threads it runs with."""

    def __init__(self):
        super().__init__()
        self.threads: set[int] = set()

    def forward(self, pixels):
        self.threads.add(torch.get_num_threads())
        a = (pixels.float().mean(dim=(-1, -2, -3)) * 1000).long() % 7
        return a, torch.zeros(a.shape), torch.zeros(a.shape[0], 1)


def test_layouts_put_every_row_in_one_process_and_group():
    from gazebench.envs.subproc import layout

    assert layout(16, 2) == ([], [[slice(0, 8)], [slice(8, 16)]])
    # this process first, the worker processes share the rest
    assert layout(16, 1, main_envs=6) == ([], [[slice(0, 6)], [slice(6, 16)]])
    groups, parts = layout(16, 1, main_envs=8, double_buffer=True)
    assert groups == [slice(0, 8), slice(8, 16)]
    assert parts == [[slice(0, 4), slice(8, 12)], [slice(4, 8), slice(12, 16)]]
    groups, parts = layout(12, 2, main_envs=4, double_buffer=True)
    rows = sorted(r for p in parts for s in p for r in range(s.start, s.stop))
    assert rows == list(range(12))
    for bad in (dict(n=16, workers=3), dict(n=16, workers=1, main_envs=16)):
        with pytest.raises(ValueError, match="divide"):
            layout(bad["n"], bad["workers"], bad.get("main_envs", 0))
    with pytest.raises(ValueError, match="halves"):
        layout(16, 1, main_envs=7, double_buffer=True)


@pytest.mark.parametrize(
    "over, message",
    [
        (["env.main_envs=16"], "env.main_envs=16: must be auto or an integer from 0 to"),
        (["env.main_envs=x"], "env.main_envs='x'"),
        (["env.main_envs=4"], "with env.workers=1 this process steps every env"),
        (["env.workers=4", "env.main_envs=5"], "the other 11 envs must divide over the"),
    ],
)
def test_bad_main_envs_are_named(tiny_cfg, over, message):
    from gazebench.envs.factory import validate_env_config
    from gazebench.runtime.errors import ConfigError

    cfg = tiny_cfg(["env.num_envs=16", *over])
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        validate_env_config(cfg.env)


@pytest.mark.slow  # env worker processes (spawn)
@pytest.mark.parametrize(
    "workers, double_buffer, main_envs",
    [
        (1, True, "auto"),  # one worker process renders while this process runs the policy
        (2, True, "auto"),  # two worker processes, double-buffered
        (2, False, "auto"),  # lock-step: this process steps 2 envs beside one worker process
        (2, True, 2),  # double-buffered: 1 env a group here, 1 in the worker process
        (2, False, 0),  # lock-step over two worker processes
    ],
    ids=["1-db", "2-db", "2-main", "2-db-main", "2-workers-only"],
)
def test_pooled_rollouts_equal_in_process_ones_and_states_cross_layouts(
    tiny_cfg, workers, double_buffer, main_envs
):
    """PipelinedCollector over a pool (double-buffered or lock-step, this process stepping a
    share or not) gives the batches (every key, episode ends and resets included) of TorchRL's
    Collector over the in-process envs, for a policy that does not sample; and an in-process
    state loads into the pool and continues the same."""
    from tensordict.nn import TensorDictModule

    from gazebench.algos.pipeline import PipelinedCollector
    from gazebench.algos.ppo import make_collector
    from gazebench.algos.ppo_env import make_ppo_env

    greedy = _Greedy()
    policy = TensorDictModule(
        greedy, in_keys=["pixels"], out_keys=["action", "action_log_prob", "state_value"]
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
    cfg.env.workers, cfg.env.double_buffer, cfg.env.main_envs = workers, double_buffer, main_envs
    pooled = make_ppo_env(cfg, seed=3)
    pool = pooled.base_env
    assert len(pool.groups) == (2 if double_buffer else 1)
    expect_main = (0 if double_buffer else 2) if main_envs == "auto" else main_envs
    assert pool.main_envs == expect_main
    assert len(pool.worker_pids()) == (1 if workers == 1 else workers - bool(expect_main))
    ref = make_collector(single, policy, 4 * 10, memory=False)
    got = make_collector(pooled, policy, 4 * 10, memory=False)
    assert isinstance(got, PipelinedCollector) and not isinstance(ref, PipelinedCollector)
    a, b = iter(ref), iter(got)
    for _ in range(3):  # 30 steps: episodes of 6 steps end and reset inside rollouts
        greedy.threads.clear()
        x = next(a)
        assert greedy.threads == {torch.get_num_threads()}  # in-process: all of them
        greedy.threads.clear()
        y = next(b)
        # over a pool, the cores its worker processes leave (lock-step as double-buffered)
        assert greedy.threads == {max(1, (os.cpu_count() or 1) - len(pool.worker_pids()))}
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


@pytest.mark.slow  # env worker processes (spawn), three tiny runs
def test_a_run_trains_the_same_weights_under_every_layout(tiny_cfg):
    """A sampling policy, resets and updates included: in-process envs, this process beside a
    worker process, and two worker processes end with the same weights (the layout changes
    where envs step, not what a run learns)."""
    from pathlib import Path

    from gazebench.runtime.checkpoint import load_checkpoint
    from gazebench.tasks import train_ppo

    weights = {}
    for name, over in {
        "in-process": [],
        "main-and-worker": ["env.workers=2"],
        "workers-only": ["env.workers=2", "env.main_envs=0"],
    }.items():
        cfg = tiny_cfg(over, sub=name)
        train_ppo.run(cfg)
        weights[name] = load_checkpoint(Path(cfg.paths.output_dir) / "checkpoints" / "latest.pt")[
            "model"
        ]
    ref = weights.pop("in-process")
    for name, got in weights.items():
        for key, value in ref.items():
            assert torch.equal(value, got[key]), (name, key)
