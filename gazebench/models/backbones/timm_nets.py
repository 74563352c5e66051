"""`backbone=timm backbone.name=<model>` (or `backbone=timm:<model>` on the command line): any
timm model as a backbone, its classifier removed (`num_classes=0`), normalised with the mean
and std of its pretrained config. Needs the optional extra: pip install 'gazebench[timm]'.

Weights: null (random init), `imagenet` (timm's pretrained weights, from the Hugging Face
cache or a download), or a local state-dict file (loaded strictly, as every backbone's).
timm models give no conv1 surgery here; `forward_features` gives the last feature map where
it is (B, C, h, w), so bottleneck fusion may use them.
"""

from __future__ import annotations

import logging

import torch
from omegaconf import DictConfig, OmegaConf

from gazebench.models.backbones.base import SPATIAL, Normalise, SpatialBackbone, register
from gazebench.models.backbones.weights import load_weights
from gazebench.runtime.errors import ConfigError

log = logging.getLogger(__name__)


def timm_module():
    try:
        import timm
    except ImportError as e:
        raise ConfigError("backbone=timm needs timm: pip install 'gazebench[timm]'") from e
    return timm


@register("timm")
class TimmBackbone(SpatialBackbone):
    """A timm model's pooled features; `features` is its `forward_features` map."""

    capabilities = frozenset({SPATIAL})

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        name = OmegaConf.select(cfg, "backbone.name")
        if not name:
            raise ConfigError(
                "backbone.name: backbone=timm needs a model, e.g. backbone=timm:convnext_small"
            )
        timm = timm_module()
        if not timm.is_model(str(name)):
            close = timm.list_models(f"*{str(name)[:6]}*")[:5]
            raise ConfigError(
                f"backbone.name={name!r}: not a timm model"
                + (f"; similar: {', '.join(close)}" if close else "")
            )

    def __init__(
        self,
        name: str,
        in_channels: int = 3,
        resolution: int = 224,
        weights: str | None = None,
    ):
        super().__init__()
        timm = timm_module()
        pretrained = weights == "imagenet"
        try:
            self.net = timm.create_model(str(name), pretrained=pretrained, num_classes=0)
        except Exception as e:  # offline: the hub download fails in several ways
            if not pretrained:
                raise
            raise ConfigError(
                f"backbone.weights=imagenet: timm's weights of {name} are not in the Hugging Face "
                f"cache and could not be downloaded ({type(e).__name__}); pass "
                "backbone.weights=<state-dict file>"
            ) from e
        if pretrained:
            self.weights_source = f"timm {name} pretrained"
            log.info("timm %s: pretrained weights", name)
        else:  # random init, or a state-dict file through the strict loader
            self.weights_source = load_weights(self.net, weights, f"timm {name}")
        cfg = getattr(self.net, "pretrained_cfg", {}) or {}
        mean, std = cfg.get("mean", (0.485, 0.456, 0.406)), cfg.get("std", (0.229, 0.224, 0.225))
        self.normalise = Normalise(tuple(mean), tuple(std))
        self.in_channels, self.out_dim = in_channels, int(self.net.num_features)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        fmap = self.net.forward_features(self.normalise(x))
        if fmap.dim() != 4:  # tokens (B, N, C), as ViTs give: not a map
            raise ConfigError("fusion=bottleneck: this timm model gives tokens, not a feature map")
        return fmap

    def pool(self, fmap: torch.Tensor) -> torch.Tensor:
        return self.net.forward_head(fmap, pre_logits=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.normalise(x))
