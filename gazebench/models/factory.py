"""Build the actor-critic from a config: fusion(backbone) -> encoder -> heads."""

from __future__ import annotations

from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from gazebench.models.policy import ActorCritic, build_actor_critic
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.validate import require_choice, require_int, select


def validate_fusion(cfg: DictConfig) -> None:
    """One-line errors for bad `fusion.*` values, before anything is built."""
    from hydra.utils import get_class

    from gazebench.models.fusion import UPSAMPLE_MODES, BottleneckFusion, WeightedFusion

    cls = get_class(cfg.fusion._target_)
    if issubclass(cls, WeightedFusion):
        require_int(cfg, "fusion.processor_stride", minimum=1)
        require_choice(cfg, "fusion.upsample", UPSAMPLE_MODES)
        channels = select(cfg, "fusion.processor_channels")
        if (
            not OmegaConf.is_list(channels)
            or len(channels) != 2
            or not all(isinstance(c, int) and not isinstance(c, bool) and c >= 1 for c in channels)
        ):
            raise ConfigError(
                f"fusion.processor_channels={channels}: must be two integers >= 1, e.g. [16, 32]"
            )
    elif issubclass(cls, BottleneckFusion):
        for key in ("gaze_channels", "attn_dim", "num_heads", "out_dim"):
            require_int(cfg, f"fusion.{key}", minimum=1)
        if cfg.fusion.attn_dim % cfg.fusion.num_heads:
            raise ConfigError(
                f"fusion.attn_dim={cfg.fusion.attn_dim}: must be divisible by "
                f"fusion.num_heads={cfg.fusion.num_heads}"
            )


def make_actor_critic(cfg: DictConfig, n_actions: int, device: Any = None) -> ActorCritic:
    """`cfg` needs `backbone`, `fusion`, `policy`, `train` and `env.resolution`; the modules
    are moved to `device` when one is given."""
    backbone = instantiate(cfg.backbone)
    fusion = instantiate(cfg.fusion)(backbone=backbone, resolution=int(cfg.env.resolution))
    ac = build_actor_critic(
        fusion,
        n_actions=n_actions,
        hidden_sizes=list(cfg.policy.hidden_sizes),
        activation=cfg.policy.activation,
        precision=cfg.train.precision,
        channels_last=bool(cfg.train.channels_last),
    )
    if device is not None:
        ac.modules().to(device)  # in place: the rollout module shares these parameters
    return ac
