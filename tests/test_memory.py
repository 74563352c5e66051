"""Recurrent memory (issue 9 §4): `policy.memory=lstm|gru` between the encoder and the heads,
trained on whole rollout segments with the state reset at episode starts, resumed exactly,
evaluated with its state carried per env, and a memory that helps where it must."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from torchrl.collectors import Collector
from torchrl.modules import set_recurrent_mode

from gazebench.algos.ppo_env import make_ppo_env
from gazebench.models.factory import make_actor_critic
from gazebench.runtime.checkpoint import load_checkpoint
from gazebench.runtime.errors import ConfigError
from gazebench.tasks import evaluate, train_ppo

# short episodes, so that resets fall inside the 32-step segments
SHORT = ["env.max_steps=10", "policy.memory_size=16"]


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_segments_recomputed_in_recurrent_mode_give_the_rollouts_log_probs(tiny_cfg, kind):
    """PPO's first ratio is exactly 1: the [B, T] pass over a segment (restarting at every
    is_init) reproduces the step-by-step rollout, across episode boundaries."""
    cfg = tiny_cfg([f"policy.memory={kind}", *SHORT])
    train_ppo.validate(cfg)
    torch.manual_seed(0)
    env = make_ppo_env(cfg, seed=0)
    ac = make_actor_critic(cfg, int(env.action_spec.space.n))
    ac.rollout_mode()
    collector = Collector(env, ac.rollout, frames_per_batch=64, total_frames=128)
    batches = list(collector)
    collector.shutdown()
    batch = batches[-1]  # the second segment starts from a carried, non-zero state
    assert batch["is_init"].any() and not batch["is_init"][:, 0].all()
    assert batch[ac.state_keys[0]][:, 0].abs().sum() > 0
    td = batch.select("pixels", "is_init", "action", *ac.state_keys)
    with torch.no_grad(), set_recurrent_mode(True):
        hidden = ac.encoder(td)["hidden"]
        logits = ac.actor.module[0].module(hidden)
        value = ac.critic.module(hidden)
    log_prob = torch.distributions.Categorical(logits=logits).log_prob(batch["action"])
    torch.testing.assert_close(log_prob, batch["action_log_prob"], atol=1e-5, rtol=0)
    torch.testing.assert_close(value, batch["state_value"], atol=1e-5, rtol=0)


def test_a_memory_run_resumes_bitwise_and_evals(tiny_cfg):
    # extended from a shorter run: a constant lr (test_ppo resumes a linear one exactly)
    over = ["policy.memory=lstm", "algo.lr.kind=constant", *SHORT]
    full = tiny_cfg(over, sub="full")
    train_ppo.validate(full)
    train_ppo.run(full)
    first = tiny_cfg([*over, "train.total_frames=128"], sub="first")
    train_ppo.run(first)
    resumed = tiny_cfg([*over, f"resume={first.paths.output_dir}"], sub="resumed")
    train_ppo.run(resumed)
    a = load_checkpoint(Path(full.paths.output_dir) / "checkpoints" / "latest.pt")
    b = load_checkpoint(Path(resumed.paths.output_dir) / "checkpoints" / "latest.pt")
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    carry = a["ppo_state"]["memory_carry"]
    assert set(carry) == {"is_init", "recurrent_state_h", "recurrent_state_c"}
    for k in carry:
        assert torch.equal(carry[k], b["ppo_state"]["memory_carry"][k]), k
    ev = tiny_cfg(
        [f"checkpoint={full.paths.output_dir}", "episodes=3"], sub="ev", config_name="eval"
    )
    assert evaluate.run(ev)["eval/episodes"] == 3
    out = json.loads((Path(ev.paths.output_dir) / "eval.json").read_text())
    assert len(out["episodes"]) == 3


@pytest.mark.parametrize(
    "overrides,match",
    [
        (["policy.memory=transformer"], "policy.memory='transformer'"),
        (["policy.memory=lstm", "policy.memory_size=0"], "policy.memory_size=0"),
        (["policy.memory=lstm", "algo.minibatch_size=48"], "multiple of algo.rollout_steps=32"),
    ],
)
def test_bad_memory_settings_are_refused(tiny_cfg, overrides, match):
    with pytest.raises(ConfigError, match=match):
        train_ppo.validate(tiny_cfg(overrides))


class CueEnv(gym.Env):
    """The target's side is shown on the first frame only (red: left, blue: right); then every
    frame is grey. Choosing left or right ends the episode, with reward 1 where it matches
    the cue; choosing at the first frame, or never, scores 0. Without memory the best is 1/2."""

    metadata: dict = {}

    def __init__(self, size: int = 32, max_steps: int = 4):
        self.size, self.max_steps = size, max_steps
        self.observation_space = gym.spaces.Box(0, 255, (size, size, 3), np.uint8)
        self.action_space = gym.spaces.Discrete(3)  # wait, left, right
        self._rng = np.random.default_rng(0)

    def _frame(self) -> np.ndarray:
        frame = np.full((self.size, self.size, 3), 128, np.uint8)
        if self.t == 0:
            frame[...] = (255, 0, 0) if self.cue == 0 else (0, 0, 255)
        return frame

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.cue, self.t = int(self._rng.integers(2)), 0
        return self._frame(), {}

    def step(self, action):
        action = int(action)
        chose = action in (1, 2)
        success = chose and self.t > 0 and action - 1 == self.cue
        self.t += 1
        done = chose or self.t >= self.max_steps
        return self._frame(), float(success), done, False, {"success": success}


def _train_on_cues(memory: str, frames: int, log_dir: Path) -> float:
    import functools

    from omegaconf import OmegaConf

    from gazebench.algos import ppo
    from gazebench.envs.vector import InProcessVectorEnv
    from gazebench.models.backbones import NatureCNN
    from gazebench.models.fusion import NoFusion
    from gazebench.models.policy import build_actor_critic
    from gazebench.runtime.metrics_log import MetricLogger

    torch.manual_seed(0)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    env = InProcessVectorEnv([CueEnv for _ in range(8)])
    env.set_seed(0)
    fusion = NoFusion(backbone=functools.partial(NatureCNN, out_dim=64), resolution=32)
    ac = build_actor_critic(fusion, 3, hidden_sizes=[], memory=memory, memory_size=32)
    cfg = OmegaConf.create({"policy": {"memory": memory, "memory_size": 32}})
    from torchrl.envs import Compose, TransformedEnv

    from gazebench.algos.ppo_env import memory_transforms

    transforms = memory_transforms(cfg)
    wrapped = TransformedEnv(env, Compose(*transforms)) if transforms else env
    algo = OmegaConf.create(
        {
            "rollout_steps": 16, "minibatch_size": 64, "epochs": 4, "gamma": 0.9,
            "gae_lambda": 0.95, "clip_epsilon": 0.2, "entropy_coef": 0.01, "value_coef": 0.5,
            "max_grad_norm": 0.5, "adam_eps": 1e-5, "value_loss": "l2",
            "advantage_norm": "minibatch", "lr": {"kind": "constant", "start": 1e-3},
        }
    )  # fmt: skip
    opt = ppo.make_optimizer(ac.parameters(), algo)
    state = ppo.PPOState()
    with MetricLogger(log_dir, tensorboard=False) as logger:
        metrics = ppo.train(wrapped, ac, algo, frames, logger, state, opt, lambda s: None, 10**9)
    wrapped.close()
    torch.set_num_threads(threads)
    return metrics["train/success_rate"]


@pytest.mark.slow  # two short trainings, over 10 s: `make test-slow` (CI runs it)
def test_memory_beats_no_memory_where_the_target_is_seen_only_at_the_start(tmp_path):
    with_memory = _train_on_cues("lstm", 6144, tmp_path / "lstm")  # 0.97 vs 0.49 on a 2-core Xeon
    without = _train_on_cues("none", 6144, tmp_path / "none")
    assert without < 0.65  # no better than guessing, up to noise (it cannot do better)
    assert with_memory > 0.85, (with_memory, without)
