"""Image backbones: image(s) in, feature vector out.

The interface is narrow. Every backbone maps a float batch (B, C, H, W) in [0, 1] to (B,
out_dim), normalising its input itself (`mean`/`std`, e.g. ImageNet's for pretrained nets).
Two capabilities are optional, and the fusions that need one check for it at config time
(`Fusion.requires`, `models.factory.validate_fusion`):

- `SPATIAL` (`SpatialBackbone`): `features(x)` gives the last feature map (B, C', h, w) and
  `pool(fmap)` the vector; bottleneck fusion attends over that map.
- `CONV_STEM` (`ConvStemBackbone`): `first_conv` and `replace_first_conv`, the conv1 surgery
  that channel fusion uses to widen the input to RGB + gaze, and `features_after_first_conv`.
  Where `raw_first_conv` (conv1 sees the input as given) weighted fusion fuses its weights
  into conv1 (`models/blockconv.py`).

A backbone is one class registered under its config names (`@register(...)`) and one
`conf/backbone/<name>.yaml`. Weights: `models/backbones/weights.py`.
"""

from __future__ import annotations

import abc

import torch
import torch.nn as nn
from omegaconf import DictConfig, OmegaConf

SPATIAL = "spatial_features"
CONV_STEM = "conv_stem"
CAPABILITY_NAMES = {SPATIAL: "a spatial feature map", CONV_STEM: "conv1 surgery"}

# A frame size: an int for square frames (`env.resolution`), or (height, width) for wide ones
# (`env.width`/`env.height`; only fusion=none takes those).
Resolution = int | tuple[int, int]


def config_frame_hw(cfg: DictConfig) -> tuple[int, int]:
    """(height, width) of the frames a run config gives its backbone (env.height/env.width,
    defaulting to env.resolution)."""
    res = int(OmegaConf.select(cfg, "env.resolution"))
    return tuple(int(OmegaConf.select(cfg, f"env.{k}") or res) for k in ("height", "width"))


def frame_hw(resolution: Resolution) -> tuple[int, int]:
    """(height, width) of `resolution`."""
    if isinstance(resolution, int):
        return resolution, resolution
    h, w = resolution
    return int(h), int(w)


# config name (conf/backbone/<name>.yaml) -> class
BACKBONES: dict[str, type[Backbone]] = {}


def register(*names: str):
    def deco(cls: type[Backbone]) -> type[Backbone]:
        for name in names:
            BACKBONES[name] = cls
        return cls

    return deco


def supporting(capability: str) -> list[str]:
    """Config names of the registered backbones that have `capability`."""
    return sorted(n for n, cls in BACKBONES.items() if capability in cls.capabilities)


class Backbone(nn.Module, abc.ABC):
    """(B, in_channels, H, W) float in [0, 1] -> (B, out_dim)."""

    in_channels: int
    out_dim: int
    capabilities: frozenset[str] = frozenset()
    #: input normalisation (per RGB channel) applied inside the backbone; None = none
    mean: tuple[float, float, float] | None = None
    std: tuple[float, float, float] | None = None

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        """Raise ConfigError (one line, naming the key) where `cfg` (the whole run config:
        `backbone.*`, `env.resolution`, `env.width`/`env.height`) cannot build this backbone."""

    @abc.abstractmethod
    def forward(self, x: torch.Tensor) -> torch.Tensor: ...


class SpatialBackbone(Backbone):
    """A backbone with a last feature map: forward = pool(features(x))."""

    capabilities = frozenset({SPATIAL})

    @abc.abstractmethod
    def features(self, x: torch.Tensor) -> torch.Tensor: ...

    @abc.abstractmethod
    def pool(self, fmap: torch.Tensor) -> torch.Tensor: ...

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pool(self.features(x))


class ConvStemBackbone(SpatialBackbone):
    """A backbone whose first layer is a Conv2d that can be replaced (conv1 surgery)."""

    capabilities = frozenset({SPATIAL, CONV_STEM})
    #: True when `first_conv` is applied to the input as given (no normalisation before it).
    raw_first_conv: bool = False

    @property
    @abc.abstractmethod
    def first_conv(self) -> nn.Conv2d: ...

    @abc.abstractmethod
    def replace_first_conv(self, conv: nn.Conv2d) -> None: ...

    @abc.abstractmethod
    def features_after_first_conv(self, h: torch.Tensor) -> torch.Tensor:
        """The rest of `features`, from the output `h` of `first_conv` (of the input as given
        where `raw_first_conv`, of the normalised input otherwise)."""


class Normalise(nn.Module):
    """(x - mean) / std on the RGB channels; extra channels (gaze) pass as they are."""

    def __init__(self, mean: tuple[float, ...], std: tuple[float, ...]):
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(std).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rgb = (x[:, :3] - self.mean) / self.std
        return rgb if x.shape[1] == 3 else torch.cat([rgb, x[:, 3:]], dim=1)
