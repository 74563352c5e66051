"""PPO parity with Stable-Baselines3 (issue 8 §2): a guard on our loss, not a benchmark.

Given the same weights and the same rollout, gazebench's advantages, loss terms and gradients
for one minibatch must equal SB3's PPO with CnnPolicy (clip 0.2, ent_coef 0.01, vf_coef 0.5,
normalize_advantage, no value clipping, max_grad_norm 0.5) within 1e-5. SB3 runs its own code
throughout: `collect_rollouts` on a scripted env, its RolloutBuffer's GAE and `PPO.train`.

Truncation. SB3 bootstraps a truncated episode in `collect_rollouts`: it adds
gamma * V(terminal_observation) to that step's reward and then treats the step as done.
gazebench keeps the reward and bootstraps V(next frame) in GAE wherever done and not
terminated. Both give r + gamma * V(s_T) - V(s_t) at that step and cut the lambda-trace there,
so the advantages are equal; the scripted rollout has a truncation mid-rollout and one at its
last step.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from omegaconf import DictConfig, OmegaConf
from stable_baselines3 import PPO
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import DummyVecEnv
from tensordict import TensorDict

from gazebench.algos import ppo
from gazebench.models.backbones import NatureCNN
from gazebench.models.fusion import NoFusion
from gazebench.models.policy import build_actor_critic

RES, N_ENVS, T, N_ACTIONS, MB = 64, 2, 8, 5, 8  # SB3's NatureCNN needs >= 36 px
GAMMA, LMBDA = 0.99, 0.95
# (env, step) where the episode ends: env 0 terminates at 2 and truncates at 5; env 1
# terminates at 4 and is truncated on the rollout's last step.
TERMINATED = {(0, 2), (1, 4)}
TRUNCATED = {(0, 5), (1, T - 1)}
ATOL = RTOL = 1e-5


def _algo(**over) -> DictConfig:
    algo = OmegaConf.load(Path(__file__).resolve().parents[1] / "conf/algo/ppo.yaml")
    algo.merge_with({"gamma": GAMMA, "gae_lambda": LMBDA, **over})
    return algo


class _ScriptedEnv(gym.Env):
    """Replays one env's frames, rewards and episode ends, whatever the actions."""

    def __init__(self, frames: np.ndarray, next_frames: np.ndarray, rewards, term, trunc):
        self.observation_space = gym.spaces.Box(0, 255, (RES, RES, 3), np.uint8)
        self.action_space = gym.spaces.Discrete(N_ACTIONS)
        self.frames, self.next_frames = frames, next_frames
        self.rewards, self.term, self.trunc = rewards, term, trunc
        self.t = 0

    def reset(self, *, seed=None, options=None):
        return self.frames[self.t], {}  # after an episode ends at t, frames[t + 1] starts the next

    def step(self, action):
        t = self.t
        self.t += 1
        return self.next_frames[t], float(self.rewards[t]), self.term[t], self.trunc[t], {}


def _rollout_data(seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    frames = rng.integers(0, 256, (N_ENVS, T + 1, RES, RES, 3), dtype=np.uint8)
    term = np.zeros((N_ENVS, T), bool)
    trunc = np.zeros((N_ENVS, T), bool)
    for b, t in TERMINATED:
        term[b, t] = True
    for b, t in TRUNCATED:
        trunc[b, t] = True
    done = term | trunc
    next_frames = frames[:, 1:].copy()
    # an episode's final frame is seen only as the next frame of its last step
    next_frames[done] = rng.integers(0, 256, (int(done.sum()), RES, RES, 3), dtype=np.uint8)
    rewards = rng.normal(size=(N_ENVS, T)).astype(np.float32)
    return dict(frames=frames, next_frames=next_frames, rewards=rewards, term=term, trunc=trunc)


def _gazebench_ac(seed: int = 0):
    torch.manual_seed(seed)
    fusion = NoFusion(backbone=lambda **kw: NatureCNN(out_dim=512, **kw), resolution=RES)
    return build_actor_critic(fusion, n_actions=N_ACTIONS)


def _pairs(ac) -> dict[str, torch.nn.Module]:
    """SB3 CnnPolicy layer name -> the gazebench layer it must equal."""
    step = ac.rollout.module
    cnn = step.encoder.fusion.backbone
    return {
        "features_extractor.cnn.0": cnn.conv[0],
        "features_extractor.cnn.2": cnn.conv[2],
        "features_extractor.cnn.4": cnn.conv[4],
        "features_extractor.linear.0": cnn.fc[1],
        "action_net": step.actor_net[1],
        "value_net": step.critic_net[1],
    }


@torch.no_grad()
def _copy_weights(ac, policy) -> None:
    sb3_modules = dict(policy.named_modules())
    for name, ours in _pairs(ac).items():
        theirs = sb3_modules[name]
        assert type(theirs) is type(ours) and theirs.weight.shape == ours.weight.shape, name
        theirs.weight.copy_(ours.weight)
        theirs.bias.copy_(ours.bias)


def _sb3_ppo(data, algo):
    envs = [
        (
            lambda b=b: _ScriptedEnv(
                *(data[k][b] for k in ("frames", "next_frames", "rewards", "term", "trunc"))
            )
        )
        for b in range(N_ENVS)
    ]
    model = PPO(
        "CnnPolicy",
        DummyVecEnv(envs),  # SB3 wraps it in VecTransposeImage: HWC -> CHW
        n_steps=T,
        batch_size=MB,
        n_epochs=1,
        gamma=GAMMA,
        gae_lambda=LMBDA,
        clip_range=algo.clip_epsilon,
        clip_range_vf=None,
        ent_coef=algo.entropy_coef,
        vf_coef=algo.value_coef,
        max_grad_norm=algo.max_grad_norm,
        normalize_advantage=True,
        learning_rate=float(algo.lr.start),
        device="cpu",
        seed=0,
    )
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def _collect(model) -> None:
    """SB3's own rollout: its truncation bootstrap, its buffer and its GAE."""
    _, callback = model._setup_learn(N_ENVS * T, callback=None)
    assert model.collect_rollouts(model.env, callback, model.rollout_buffer, n_rollout_steps=T)


def _gazebench_batch(ac, data, actions: torch.Tensor) -> TensorDict:
    """The same rollout as a TorchRL [B, T] batch, valued by gazebench's own modules."""
    done = data["term"] | data["trunc"]
    batch = TensorDict(
        {
            "pixels": torch.from_numpy(data["frames"][:, :T]),
            "action": actions,
            "next": {
                "pixels": torch.from_numpy(data["next_frames"]),
                "reward": torch.from_numpy(data["rewards"]).unsqueeze(-1),
                "done": torch.from_numpy(done).unsqueeze(-1),
                "terminated": torch.from_numpy(data["term"]).unsqueeze(-1),
            },
        },
        [N_ENVS, T],
    )
    with torch.no_grad():
        td = ac.critic(ac.encoder(batch.select("pixels", "action")))
        batch["state_value"] = td["state_value"]
        batch["action_log_prob"] = ac.actor.get_dist(td).log_prob(actions)
    return batch


@torch.no_grad()
def _perturb(ac, scale: float = 0.3, seed: int = 1) -> None:
    """New weights after the rollout, so the minibatch's ratios are not 1 and some clip."""
    g = torch.Generator().manual_seed(seed)
    for p in ac.parameters():
        p.add_(
            torch.randn(p.shape, generator=g)
            * scale
            * max(float(p.std()) if p.numel() > 1 else 0.0, 0.1)
        )


class _Setup:
    """One scripted rollout in SB3 and gazebench, advantages computed by each."""

    def __init__(self, algo):
        torch.set_num_threads(1)
        self.algo = algo
        self.data = _rollout_data()
        self.ac = _gazebench_ac()
        self.model = _sb3_ppo(self.data, algo)
        _copy_weights(self.ac, self.model.policy)
        _collect(self.model)
        buf = self.model.rollout_buffer
        actions = torch.from_numpy(buf.actions[..., 0].T.copy()).long()  # [T, B, 1] -> [B, T]
        self.batch = _gazebench_batch(self.ac, self.data, actions)
        ppo.add_advantages(self.batch, self.ac, GAMMA, LMBDA)
        self.sb3 = {  # [T, B] -> [B, T], before SB3's get() flattens them in place
            k: torch.from_numpy(getattr(buf, k).T.copy())
            for k in ("values", "log_probs", "advantages", "returns")
        }


def _close(a, b, what: str) -> None:
    torch.testing.assert_close(a, b, atol=ATOL, rtol=RTOL, msg=lambda m: f"{what}: {m}")


def test_architecture_and_shared_encoder_match_sb3_cnn_policy():
    ac, model = _gazebench_ac(), _sb3_ppo(_rollout_data(), _algo())
    policy = model.policy
    # one NatureCNN read by both heads, as gazebench's encoder; no MLP layers between
    assert policy.share_features_extractor
    assert policy.pi_features_extractor is policy.vf_features_extractor is policy.features_extractor
    assert not list(policy.mlp_extractor.parameters())
    pairs = _pairs(ac)
    mapped = {f"{n}.{p}" for n in pairs for p in ("weight", "bias")}
    assert mapped == {n for n, _ in policy.named_parameters()}
    assert sum(p.numel() for p in policy.parameters()) == sum(p.numel() for p in ac.parameters())


def test_rollout_values_and_advantages_match_sb3_with_truncation():
    s = _Setup(_algo())
    # forward parity: the same values and log-probs of SB3's actions
    _close(s.batch["state_value"].squeeze(-1), s.sb3["values"], "values")
    _close(s.batch["action_log_prob"], s.sb3["log_probs"], "log-probs")
    # GAE: TorchRL with terminated/done vs SB3 with the reward bootstrapped on truncation
    _close(s.batch["advantage"].squeeze(-1), s.sb3["advantages"], "advantages")
    _close(s.batch["value_target"].squeeze(-1), s.sb3["returns"], "returns")

    # The check can fail: treating truncation as termination (no bootstrap) breaks it at the
    # truncated steps, and earlier steps of those episodes through the lambda-trace.
    wrong = s.batch.clone()
    wrong["next", "terminated"] = wrong["next", "done"].clone()
    ppo.add_advantages(wrong, s.ac, GAMMA, LMBDA)
    diff = (wrong["advantage"] - s.batch["advantage"]).abs().squeeze(-1)
    for b, t in TRUNCATED:
        assert diff[b, t] > 1e-3
    assert diff[0, 3] > 1e-3 and diff[0, 2] < 1e-6  # env 0's second episode is steps 3..5


def _sb3_minibatch(s: _Setup, idx: np.ndarray) -> dict:
    """SB3's PPO.train on exactly the minibatch `idx`: logged terms, gradient norm, grads.

    Its optimiser step is skipped, so SB3's weights stay equal to gazebench's for the next call.
    """
    policy, buf = s.model.policy, s.model.rollout_buffer
    next(buf.get(len(idx)))  # flattens the buffer [T, B] -> [B * T] (index b * T + t)
    seen: dict = {}
    real_clip = torch.nn.utils.clip_grad_norm_

    def clip_spy(params, max_norm, *args, **kwargs):
        seen["norm"] = real_clip(params, max_norm, *args, **kwargs)
        seen["grads"] = {n: p.grad.clone() for n, p in policy.named_parameters()}
        return seen["norm"]

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(buf, "get", lambda batch_size: iter([buf._get_samples(idx)]))
        mp.setattr(torch.nn.utils, "clip_grad_norm_", clip_spy)
        mp.setattr(policy.optimizer, "step", lambda *a, **k: None)
        s.model.train()
    seen["log"] = dict(s.model.logger.name_to_value)
    return seen


def _gazebench_minibatch(s: _Setup, algo, idx: np.ndarray) -> dict:
    """gazebench's update on the same minibatch, as `ppo.train` runs it."""
    loss_module = ppo.make_loss(s.ac, algo)
    params = [p for p in s.ac.parameters() if p.requires_grad]
    flat = s.batch.select(*[k for k in ppo._MINIBATCH_KEYS if k in s.batch.keys()]).reshape(-1)
    if algo.advantage_norm == "batch":
        flat["advantage"] = ppo.normalize_advantage(flat["advantage"])
    loss, terms = ppo.minibatch_loss(
        loss_module, s.ac, flat[torch.from_numpy(idx)], algo.advantage_norm == "minibatch"
    )
    for p in params:
        p.grad = None
    loss.backward()
    norm = torch.nn.utils.clip_grad_norm_(params, algo.max_grad_norm)
    return {"loss": loss.detach(), "norm": norm, **terms}


@pytest.fixture(scope="module")
def trained() -> _Setup:
    """One rollout, then new weights (the same in both) for the minibatch tests to share."""
    s = _Setup(_algo())
    _perturb(s.ac)
    _copy_weights(s.ac, s.model.policy)
    return s


def _compare(s: _Setup, algo, idx: np.ndarray) -> tuple[dict, dict]:
    return _gazebench_minibatch(s, algo, idx), _sb3_minibatch(s, idx)


MB_IDX = np.random.default_rng(2).permutation(N_ENVS * T)[:MB]


def _assert_parity(ours: dict, theirs: dict, s: _Setup) -> None:
    log = theirs["log"]
    t = lambda v: torch.tensor(float(v))  # noqa: E731
    _close(ours["policy"], t(log["train/policy_gradient_loss"]), "policy loss")
    # SB3 logs the unscaled MSE and -mean entropy; gazebench's terms carry the coefficients
    _close(ours["value"], t(s.algo.value_coef * log["train/value_loss"]), "value loss")
    _close(-ours["entropy"], t(log["train/entropy_loss"]), "entropy")
    _close(ours["loss"], t(log["train/loss"]), "total loss")
    _close(ours["kl"], t(log["train/approx_kl"]), "approx_kl")
    _close(ours["clip"], t(log["train/clip_fraction"]), "clip fraction")
    _close(ours["norm"], theirs["norm"], "gradient norm before clipping")
    ac_params = {id(p): p for p in s.ac.parameters()}
    for name, layer in _pairs(s.ac).items():
        for p in ("weight", "bias"):
            ours_p = getattr(layer, p)
            assert id(ours_p) in ac_params
            _close(ours_p.grad, theirs["grads"][f"{name}.{p}"], f"grad {name}.{p}")


def test_minibatch_loss_and_gradients_match_sb3(trained):
    ours, theirs = _compare(trained, trained.algo, MB_IDX)
    assert 0.0 < float(ours["clip"]) < 1.0, "the minibatch must exercise clipping"
    assert float(ours["norm"]) > trained.algo.max_grad_norm, "and gradient clipping"
    _assert_parity(ours, theirs, trained)


@pytest.mark.parametrize(
    "override, term",
    [
        ({"advantage_norm": "batch"}, "policy"),  # normalised over the rollout, not the minibatch
        ({"advantage_norm": "none"}, "policy"),
        ({"value_loss": "smooth_l1"}, "value"),  # 0.5 * d^2 for |d| < 1: half SB3's MSE
    ],
)
def test_non_sb3_settings_break_parity(trained, override, term):
    ours, theirs = _compare(trained, _algo(**override), MB_IDX)
    with pytest.raises(AssertionError):
        _assert_parity(ours, theirs, trained)
    sb3_term = {"policy": "train/policy_gradient_loss", "value": "train/value_loss"}[term]
    scale = trained.algo.value_coef if term == "value" else 1.0
    assert abs(float(ours[term]) - scale * theirs["log"][sb3_term]) > 1e-3


def test_batch_advantage_norm_equals_sb3_when_the_minibatch_is_the_rollout(trained):
    idx = np.random.default_rng(3).permutation(N_ENVS * T)
    ours, theirs = _compare(trained, _algo(advantage_norm="batch"), idx)
    _assert_parity(ours, theirs, trained)


def test_advantage_normalisation_is_sb3s_even_for_near_equal_advantages():
    adv = 1e-7 * torch.tensor([[-1.0], [0.0], [1.0], [2.0]])
    sb3_norm = (adv - adv.mean()) / (adv.std() + 1e-8)
    _close(ppo.normalize_advantage(adv), sb3_norm, "normalised advantage")
    # TorchRL's ClipPPOLoss normalisation divides by std.clamp_min(1e-6) here: 10x smaller
    from torchrl._utils import _standardize

    assert not torch.allclose(_standardize(adv), sb3_norm, atol=1e-2)
    one = torch.tensor([[2.5]])
    assert torch.equal(ppo.normalize_advantage(one), one)  # SB3 skips a minibatch of one


@pytest.mark.parametrize("kind", ["constant", "linear"])
def test_sb3_peer_runs_every_update_at_our_learning_rate(kind):
    """The peer's schedule (bench ppo, scripts/sb3_peer.py): SB3's own learn loop sets each
    update's lr; it must be the lr that gazebench's `train` gives that update, over a total
    that is not a multiple of the update (the last update runs past it, as in both loops)."""
    import math

    from gazebench.bench.suites import sb3_learning_rate

    algo = OmegaConf.create({"lr": {"kind": kind, "start": 3e-4, "end": 1e-5}})
    n_envs, n_steps, total = 2, 8, 100  # 16 frames an update, 7 updates
    seen: list[float] = []

    class Recorder(PPO):
        def train(self) -> None:
            super().train()
            seen.append(self.policy.optimizer.param_groups[0]["lr"])

    venv = DummyVecEnv([lambda: gym.make("CartPole-v1")] * n_envs)
    model = Recorder(
        "MlpPolicy",
        venv,
        n_steps=n_steps,
        batch_size=16,
        n_epochs=1,
        device="cpu",
        seed=0,
        learning_rate=sb3_learning_rate(algo, total, n_envs * n_steps),
    )
    model.learn(total_timesteps=total)
    n = math.ceil(total / (n_envs * n_steps))
    assert len(seen) == n
    want = [ppo.learning_rate(algo, k / n) for k in range(n)]
    assert seen == pytest.approx(want, rel=1e-12)
    assert (kind == "linear") == (seen[-1] < seen[0])
