"""Actor-critic for pixel observations: an encoder (fusion over a backbone), then two heads.

The encoder runs once per batch and writes `hidden`; the actor and critic heads read it. PPO
runs the encoder once per minibatch and hands `hidden` to ClipPPOLoss, instead of letting the
loss run a shared trunk twice (once for the actor, once for the critic).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import torch
import torch.nn as nn
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import ProbabilisticActor, ValueOperator

from gazebench.models.frozen import FEATURES_KEY, FeatureEncoder, FrozenFeatures
from gazebench.models.fusion import Fusion
from gazebench.models.init import orthogonal_
from gazebench.runtime.errors import ConfigError

ACTIVATIONS = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU, "gelu": nn.GELU}
# bf16 autocast is offered, but fp32 is the default: in the whole PPO loop (batch-4 rollout
# forwards, batch-64 updates) autocast's casts cost more than AMX saves on the CPUs we
# measured (`gazebench bench ppo train.precision=bf16` against the default).
PRECISIONS = ("fp32", "bf16")
# policy.memory: a recurrent layer between the encoder and the heads (Peek-a-bot: an LSTM of
# 128), with TorchRL's LSTMModule / GRUModule; the keys of its carried state per kind.
MEMORY_KINDS = ("none", "lstm", "gru")
MEMORY_STATE_KEYS = {
    "lstm": ("recurrent_state_h", "recurrent_state_c"),
    "gru": ("recurrent_state",),
}


def memory_module(kind: str, input_size: int, size: int) -> TensorDictModule:
    """TorchRL's LSTMModule or GRUModule: `embed` (+ `is_init`, the carried state) -> `hidden`
    (+ the next state). In recurrent mode it runs whole [B, T] segments, restarting at every
    `is_init`; otherwise one step."""
    from torchrl.modules import GRUModule, LSTMModule

    cls = {"lstm": LSTMModule, "gru": GRUModule}[kind]
    return cls(input_size=input_size, hidden_size=size, in_key="embed", out_key="hidden")


class PixelEncoder(nn.Module):
    """uint8 HWC frames (any leading dims) -> float features, one cast and no copy.

    Permuting HWC to CHW gives channels_last strides for free, which oneDNN convolutions prefer.
    """

    def __init__(self, fusion: Fusion, precision: str = "fp32", channels_last: bool = True):
        super().__init__()
        self.fusion = fusion
        self.out_dim = fusion.out_dim
        self.precision = precision
        self.channels_last = channels_last
        if channels_last:
            self.fusion.to(memory_format=torch.channels_last)

    def _autocast(self, device: torch.device) -> contextlib.AbstractContextManager:
        if self.precision == "bf16":
            return torch.autocast(device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def forward(self, pixels: torch.Tensor, gaze: torch.Tensor | None = None) -> torch.Tensor:
        lead = pixels.shape[:-3]
        # Under bf16 autocast the first conv casts its input to bf16 anyway: cast uint8 once.
        dtype = torch.bfloat16 if self.precision == "bf16" else torch.float32
        x = pixels.reshape(-1, *pixels.shape[-3:]).permute(0, 3, 1, 2).to(dtype).div_(255.0)
        if not self.channels_last:
            x = x.contiguous()
        g = None
        if gaze is not None:  # uint8 (.., 1, H, W) from GazeTransform, scaled to [0, 1] like RGB
            g = gaze.reshape(-1, *gaze.shape[-3:]).to(dtype)
            if gaze.dtype == torch.uint8:
                g = g.div_(255.0)
        with self._autocast(x.device):
            h = self.fusion(x, g)
        return h.float().reshape(*lead, -1)


def _mlp(in_dim: int, sizes: list[int], activation: str) -> tuple[nn.Module, int]:
    layers: list[nn.Module] = []
    for size in sizes:
        layers += [orthogonal_(nn.Linear(in_dim, size)), ACTIVATIONS[activation]()]
        in_dim = size
    return nn.Sequential(*layers), in_dim


class _RolloutStep(nn.Module):
    """Encoder, sampled action, its log-prob and the value in one call.

    The same networks and the same Categorical as `policy`, without TensorDictSequential's
    per-module bookkeeping, which costs about as much as the forward itself at rollout batch sizes.
    """

    def __init__(self, encoder: PixelEncoder, actor_net: nn.Module, critic_net: nn.Module):
        super().__init__()
        self.encoder, self.actor_net, self.critic_net = encoder, actor_net, critic_net

    def forward(self, pixels: torch.Tensor, gaze: torch.Tensor | None = None):
        hidden = self.encoder(pixels) if gaze is None else self.encoder(pixels, gaze)
        dist = torch.distributions.Categorical(logits=self.actor_net(hidden), validate_args=False)
        action = dist.sample()
        return action, dist.log_prob(action), self.critic_net(hidden)


class _RecurrentRolloutStep(nn.Module):
    """`_RolloutStep` with the memory between encoder and heads, one step at a time: the
    carried state is zeroed where `is_init` (an episode's first step), as TorchRL's module
    does, and the next state goes out as `("next", <state key>)`, which the collector carries
    to the following step."""

    def __init__(self, encoder: nn.Module, memory: TensorDictModule, actor_net, critic_net):
        super().__init__()
        self.encoder, self.actor_net, self.critic_net = encoder, actor_net, critic_net
        self.rnn = memory.lstm if hasattr(memory, "lstm") else memory.gru
        self.lstm = hasattr(memory, "lstm")

    def forward(self, *args: torch.Tensor):
        n_state = 2 if self.lstm else 1
        *inputs, is_init = args[: len(args) - n_state]
        states = args[len(args) - n_state :]
        embed = self.encoder(*inputs)
        fresh = is_init.reshape(-1, 1, 1)
        # (B, layers, H) -> (layers, B, H), zero at an episode's first step
        h0 = [torch.where(fresh, 0.0, st).transpose(0, 1).contiguous() for st in states]
        out, nxt = self.rnn(embed.unsqueeze(1), tuple(h0) if self.lstm else h0[0])
        hidden = out.squeeze(1)
        nxt = nxt if self.lstm else (nxt,)
        dist = torch.distributions.Categorical(logits=self.actor_net(hidden), validate_args=False)
        action = dist.sample()
        return (
            action,
            dist.log_prob(action),
            self.critic_net(hidden),
            *[st.transpose(0, 1) for st in nxt],
        )


@dataclass
class ActorCritic:
    """The TorchRL modules PPO needs, sharing one encoder."""

    encoder: TensorDictModule  # pixels (+ gaze) -> hidden
    actor: ProbabilisticActor  # hidden -> logits, action, log-prob
    critic: ValueOperator  # hidden -> state_value
    policy: TensorDictSequential  # encoder, actor, critic
    rollout: TensorDictModule  # the same, fused: what the collector runs
    # backbone.frozen=true: the fixed extractor whose `features` the encoder reads (the env
    # computes them; `act` computes them itself where a batch has only pixels)
    frozen: FrozenFeatures | None = None
    # policy.memory: "none", or the recurrent layer's kind (its state keys: `state_keys`)
    memory: str = "none"

    @property
    def state_keys(self) -> tuple[str, ...]:
        return MEMORY_STATE_KEYS.get(self.memory, ())

    def parameters(self):
        return nn.ModuleList([self.encoder, self.actor, self.critic]).parameters()

    def modules(self) -> nn.ModuleDict:
        """Every module whose weights a checkpoint holds (with a frozen extractor, it too)."""
        mods = {"encoder": self.encoder, "actor": self.actor, "critic": self.critic}
        if self.frozen is not None:
            mods["frozen"] = self.frozen
        return nn.ModuleDict(mods)

    @torch.no_grad()
    def act(self, obs: TensorDictBase, greedy: bool = False) -> torch.Tensor:
        """Actions (B,) for a batch of observations (`pixels`, and `gaze` where the fusion
        reads it), sampled from the policy or, with `greedy`, its most likely ones. The
        network's mode is the caller's: `rollout_mode()` first for eval. `obs` is not
        modified. A memory policy also needs `is_init` and its state: `act_with_state`."""
        return self.act_with_state(obs, greedy)[0]

    @torch.no_grad()
    def act_with_state(
        self, obs: TensorDictBase, greedy: bool = False
    ) -> tuple[torch.Tensor, TensorDictBase | None]:
        """`act`, plus (memory policies) the next carried state: `obs` holds `is_init` (B, 1)
        and the state keys (B, layers, size), zeros for a new episode."""
        mode = ExplorationType.DETERMINISTIC if greedy else ExplorationType.RANDOM
        if self.frozen is not None and FEATURES_KEY not in obs.keys():
            obs = obs.copy().set(FEATURES_KEY, self.frozen(obs[self.frozen.input_key]))
        with set_exploration_type(mode):
            out = self.actor(self.encoder(obs.select(*self.encoder.in_keys)))
        nxt = out["next"].select(*self.state_keys) if self.state_keys else None
        return out["action"], nxt

    def rollout_mode(self) -> None:
        """Eval mode for collecting (and for GAE's extra values): BatchNorm reads its running
        statistics and dropout is off, so an action's log-prob does not depend on which
        other envs share its batch (SB3's `set_training_mode(False)`)."""
        self.modules().eval()

    def update_mode(self) -> None:
        """Train mode for PPO's epochs, but with normalisation statistics frozen: a BatchNorm
        in train mode would normalise each minibatch by its own statistics, so the update's
        log-probs would differ from the rollout's before any weight changed, and PPO's ratio
        would start away from 1. Frozen statistics (running means, as in the rollout) keep the
        first ratio at 1; the norm layers' affine weights still learn. Dropout, where a
        backbone has it, is on."""
        self.modules().train()
        for m in self.modules().modules():
            if isinstance(m, nn.modules.batchnorm._NormBase):
                m.eval()


def build_actor_critic(
    fusion: Fusion | None,
    n_actions: int,
    hidden_sizes: list[int] | None = None,
    activation: str = "relu",
    precision: str = "fp32",
    channels_last: bool = True,
    frozen: FrozenFeatures | None = None,
    critic_hidden_sizes: list[int] | None = None,
    memory: str = "none",
    memory_size: int = 128,
) -> ActorCritic:
    """Heads over `fusion(backbone)` on pixels, or, with `frozen` (and no fusion), over the
    frozen extractor's features; with `memory` (lstm | gru), over a recurrent layer of
    `memory_size` on top of the encoder, shared by both heads."""
    if activation not in ACTIVATIONS:
        raise ConfigError(
            f"policy.activation={activation!r}: must be one of {', '.join(ACTIVATIONS)}"
        )
    if precision not in PRECISIONS:
        raise ConfigError(f"train.precision={precision!r}: must be one of {', '.join(PRECISIONS)}")
    if frozen is not None:
        encoder_net: nn.Module = FeatureEncoder(frozen.out_dim)
        in_keys = [FEATURES_KEY]
    else:
        encoder_net = PixelEncoder(fusion, precision, channels_last)
        in_keys = ["pixels", "gaze"] if fusion.uses_gaze else ["pixels"]
    if memory not in MEMORY_KINDS:
        raise ConfigError(f"policy.memory={memory!r}: must be one of {', '.join(MEMORY_KINDS)}")
    head_in = encoder_net.out_dim
    mem = None
    if memory == "none":
        encoder = TensorDictModule(encoder_net, in_keys=in_keys, out_keys=["hidden"])
    else:
        mem = memory_module(memory, encoder_net.out_dim, int(memory_size))
        encoder = TensorDictSequential(
            TensorDictModule(encoder_net, in_keys=in_keys, out_keys=["embed"]), mem
        )
        head_in = int(memory_size)
    actor_mlp, a_dim = _mlp(head_in, list(hidden_sizes or []), activation)
    critic_sizes = hidden_sizes if critic_hidden_sizes is None else critic_hidden_sizes
    critic_mlp, c_dim = _mlp(head_in, list(critic_sizes or []), activation)
    # Small actor init keeps the first policy near uniform (Andrychowicz et al. 2021, §3.2).
    actor_net = nn.Sequential(actor_mlp, orthogonal_(nn.Linear(a_dim, n_actions), gain=0.01))
    critic_net = nn.Sequential(critic_mlp, orthogonal_(nn.Linear(c_dim, 1), gain=1.0))
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=["hidden"], out_keys=["logits"]),
        in_keys=["logits"],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
    )
    critic = ValueOperator(critic_net, in_keys=["hidden"])
    policy = TensorDictSequential(encoder, actor, critic)
    if mem is None:
        rollout = TensorDictModule(
            _RolloutStep(encoder_net, actor_net, critic_net),
            in_keys=in_keys,
            out_keys=["action", "action_log_prob", "state_value"],
        )
    else:
        keys = list(MEMORY_STATE_KEYS[memory])
        rollout = TensorDictModule(
            _RecurrentRolloutStep(encoder_net, mem, actor_net, critic_net),
            in_keys=[*in_keys, "is_init", *keys],
            out_keys=["action", "action_log_prob", "state_value", *[("next", k) for k in keys]],
        )
    return ActorCritic(encoder, actor, critic, policy, rollout, frozen, memory)
