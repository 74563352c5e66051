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
