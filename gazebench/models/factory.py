"""Build the actor-critic from a config: fusion(backbone) -> encoder -> heads."""

from __future__ import annotations

from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig

from gazebench.models.policy import ActorCritic, build_actor_critic
from gazebench.runtime.errors import ConfigError


def validate_fusion(cfg: DictConfig) -> None:
    """One-line errors for bad `fusion.*` values, before anything is built: the fusion class
    named by `fusion._target_` checks its own keys (`Fusion.validate_config`)."""
    from hydra.utils import get_class

    from gazebench.models.fusion import Fusion

    target = cfg.fusion._target_
    try:
        cls = get_class(str(target))
    except Exception as e:  # hydra raises ImportError or ValueError wrapped variously
        raise ConfigError(f"fusion._target_={target!r}: cannot be imported") from e
    if not (isinstance(cls, type) and issubclass(cls, Fusion)):
        raise ConfigError(f"fusion._target_={target!r}: not a gazebench.models.fusion.Fusion")
    cls.validate_config(cfg)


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
