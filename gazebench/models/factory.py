"""Build the actor-critic from a config: fusion(backbone) -> encoder -> heads."""

from __future__ import annotations

from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from gazebench.models.frozen import FrozenFeatures
from gazebench.models.policy import ActorCritic, build_actor_critic
from gazebench.runtime.errors import ConfigError


def validate_fusion(cfg: DictConfig) -> None:
    """One-line errors for bad `fusion.*` values, before anything is built: the fusion class
    named by `fusion._target_` checks its own keys (`Fusion.validate_config`)."""
    from hydra.utils import get_class

    from gazebench.models.fusion import Fusion, NoFusion

    target = cfg.fusion._target_
    try:
        cls = get_class(str(target))
    except Exception as e:  # hydra raises ImportError or ValueError wrapped variously
        raise ConfigError(f"fusion._target_={target!r}: cannot be imported") from e
    if not (isinstance(cls, type) and issubclass(cls, Fusion)):
        raise ConfigError(f"fusion._target_={target!r}: not a gazebench.models.fusion.Fusion")
    cls.validate_config(cfg)
    validate_heads(cfg)
    backbone = backbone_class(cfg)
    fusion = cls.__name__.removesuffix("Fusion").lower()  # ChannelFusion -> channel
    if is_frozen(cfg) and cls.uses_gaze:
        raise ConfigError(
            f"backbone.frozen=true computes fixed features before the policy, so fusion={fusion} "
            "has no backbone input to fuse gaze into: use fusion=none (or backbone.frozen=false)"
        )
    frame = frame_resolution(cfg)
    if not isinstance(frame, int) and cls is not NoFusion:
        h, w = frame
        raise ConfigError(
            f"env.width={w}, env.height={h}: fusion={fusion} fuses a square gaze heatmap; wide "
            "frames take fusion=none (or set env.width=env.height)"
        )
    missing = sorted(cls.requires - backbone.capabilities)
    if missing:
        from gazebench.models.backbones import CAPABILITY_NAMES, supporting

        need = missing[0]
        raise ConfigError(
            f"fusion={fusion} needs a backbone with {CAPABILITY_NAMES[need]}, which "
            f"{backbone.__name__} has not; backbones that have it: {', '.join(supporting(need))}"
        )
    backbone.check_config(cfg)


def validate_heads(cfg: DictConfig) -> None:
    """`policy.hidden_sizes` and `policy.critic_hidden_sizes` (lists of layer widths) and
    `policy.activation`, with one-line errors."""
    from gazebench.models.policy import ACTIVATIONS

    for key in ("hidden_sizes", "critic_hidden_sizes"):
        sizes = OmegaConf.select(cfg, f"policy.{key}")
        if sizes is None and key == "critic_hidden_sizes":
            continue
        if not OmegaConf.is_list(sizes) or not all(
            isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in sizes
        ):
            raise ConfigError(
                f"policy.{key}={sizes}: must be a list of layer widths >= 1, e.g. [128] or []"
            )
    from gazebench.models.policy import MEMORY_KINDS

    memory = OmegaConf.select(cfg, "policy.memory", default="none")
    if memory not in MEMORY_KINDS:
        raise ConfigError(f"policy.memory={memory!r}: must be one of {', '.join(MEMORY_KINDS)}")
    size = OmegaConf.select(cfg, "policy.memory_size", default=128)
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        raise ConfigError(f"policy.memory_size={size!r}: must be an integer >= 1")
    activation = OmegaConf.select(cfg, "policy.activation")
    if activation not in ACTIVATIONS:
        raise ConfigError(
            f"policy.activation={activation!r}: must be one of {', '.join(ACTIVATIONS)}"
        )


def backbone_class(cfg: DictConfig) -> type:
    """The class of `backbone._target_`, with `backbone.frozen` checked; the class's own
    `check_config` (shapes, arch) runs after the fusion's capability check."""
    from hydra.utils import get_class

    from gazebench.models.backbones import Backbone

    target = OmegaConf.select(cfg, "backbone._target_")
    try:
        cls = get_class(str(target))
    except Exception as e:  # hydra raises ImportError or ValueError wrapped variously
        raise ConfigError(f"backbone._target_={target!r}: cannot be imported") from e
    if not (isinstance(cls, type) and issubclass(cls, Backbone)):
        raise ConfigError(
            f"backbone._target_={target!r}: not a gazebench.models.backbones.Backbone"
        )
    frozen = OmegaConf.select(cfg, "backbone.frozen", default=False)
    if not isinstance(frozen, bool):
        raise ConfigError(f"backbone.frozen={frozen!r}: must be true or false")
    return cls


# Keys of `backbone:` that say how the policy uses it, not constructor arguments. `freeze`:
# the name in configs saved before `frozen` (it was never read with a true value).
_USE_KEYS = ("frozen", "freeze")


def frame_resolution(cfg: DictConfig) -> int | tuple[int, int]:
    """The frame size the networks see: an int for square frames, (height, width) for wide
    ones (`env.width`/`env.height`, which default to `env.resolution`)."""
    res = int(cfg.env.resolution)
    w = int(OmegaConf.select(cfg, "env.width") or res)
    h = int(OmegaConf.select(cfg, "env.height") or res)
    return w if w == h else (h, w)


def backbone_input(cfg: DictConfig) -> str:
    """The observation entry the backbone reads: `pixels`, or `segmentation` (oracle_boxes)."""
    return str(getattr(backbone_class(cfg), "input_key", "pixels"))


def is_frozen(cfg: DictConfig) -> bool:
    return bool(OmegaConf.select(cfg, "backbone.frozen", default=False))


def backbone_factory(cfg: DictConfig):
    """`backbone:` as a partial (in_channels, resolution to come), without its use keys."""
    spec = OmegaConf.to_container(cfg.backbone, resolve=True)
    for key in _USE_KEYS:
        spec.pop(key, None)
    return instantiate(spec)


def make_frozen_features(cfg: DictConfig, device: Any = None) -> FrozenFeatures | None:
    """The frozen feature extractor of a `backbone.frozen=true` config, else None."""
    if not is_frozen(cfg):
        return None
    frozen = FrozenFeatures(backbone_factory(cfg)(in_channels=3, resolution=frame_resolution(cfg)))
    return frozen.to(device) if device is not None else frozen


def make_actor_critic(
    cfg: DictConfig, n_actions: int, device: Any = None, frozen: FrozenFeatures | None = None
) -> ActorCritic:
    """`cfg` needs `backbone`, `fusion`, `policy`, `train` and `env.resolution`; the modules
    are moved to `device` when one is given. With `backbone.frozen=true` the heads read the
    features of `frozen` (the one the env computes them with; built here when not given)."""
    fusion = None
    if is_frozen(cfg):
        frozen = frozen if frozen is not None else make_frozen_features(cfg)
    else:
        fusion = instantiate(cfg.fusion)(
            backbone=backbone_factory(cfg), resolution=frame_resolution(cfg)
        )
    ac = build_actor_critic(
        fusion,
        n_actions=n_actions,
        hidden_sizes=list(cfg.policy.hidden_sizes),
        critic_hidden_sizes=(
            None
            if OmegaConf.select(cfg, "policy.critic_hidden_sizes") is None
            else list(cfg.policy.critic_hidden_sizes)
        ),
        activation=cfg.policy.activation,
        precision=cfg.train.precision,
        channels_last=bool(cfg.train.channels_last),
        frozen=frozen,
        memory=str(OmegaConf.select(cfg, "policy.memory", default="none") or "none"),
        memory_size=int(OmegaConf.select(cfg, "policy.memory_size", default=128) or 128),
    )
    if device is not None:
        ac.modules().to(device)  # in place: the rollout module shares these parameters
    return ac
