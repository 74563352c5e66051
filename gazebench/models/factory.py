"""Build the actor-critic from a config: fusion(backbone) -> encoder -> heads."""

from __future__ import annotations

from hydra.utils import instantiate
from omegaconf import DictConfig

from gazebench.models.policy import ActorCritic, build_actor_critic


def make_actor_critic(cfg: DictConfig, n_actions: int) -> ActorCritic:
    """`cfg` needs `backbone`, `fusion`, `policy`, `train` and `env.resolution`."""
    backbone = instantiate(cfg.backbone)
    fusion = instantiate(cfg.fusion)(backbone=backbone, resolution=int(cfg.env.resolution))
    return build_actor_critic(
        fusion,
        n_actions=n_actions,
        hidden_sizes=list(cfg.policy.hidden_sizes),
        activation=cfg.policy.activation,
        precision=cfg.train.precision,
        channels_last=bool(cfg.train.channels_last),
    )
