"""Gaze fusion: how a gaze heatmap enters the policy's image encoder.

Every fusion module maps `rgb` (B, 3, H, W) in [0, 1] and an optional `gaze` (B, 1, H, W) in
[0, 1] to a feature vector (B, out_dim), and works with any backbone in `models.backbones`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F
from omegaconf import DictConfig, OmegaConf

from gazebench.models.backbones import CONV_STEM, SPATIAL, Backbone, ConvStemBackbone
from gazebench.models.blockconv import block_weighted_conv, block_weighting_fits
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.validate import require_choice, require_int, select

BackboneFactory = Callable[..., Backbone]


class Fusion(nn.Module):
    """Base of the fusions. A new fusion is a subclass here and a `conf/fusion/<name>.yaml`
    whose `_target_` names it; it checks its own config keys in `validate_config`."""

    uses_gaze: bool = False
    #: backbone capabilities (`models.backbones.SPATIAL`, `CONV_STEM`) this fusion needs,
    #: checked at config time against `backbone._target_`
    requires: frozenset[str] = frozenset()
    out_dim: int

    @classmethod
    def validate_config(cls, cfg: DictConfig) -> None:
        """Raise ConfigError (one line, naming the `fusion.*` key) for a bad value in `cfg`."""


class NoFusion(Fusion):
    """The baseline: the backbone sees only RGB."""

    uses_gaze = False

    def __init__(self, backbone: BackboneFactory, resolution: int):
        super().__init__()
        self.backbone = backbone(in_channels=3, resolution=resolution)
        self.out_dim = self.backbone.out_dim

    def forward(self, rgb: torch.Tensor, gaze: torch.Tensor | None = None) -> torch.Tensor:
        return self.backbone(rgb)


def _require_gaze(fusion: Fusion, gaze: torch.Tensor | None) -> torch.Tensor:
    if gaze is None:
        raise ValueError(f"{type(fusion).__name__} needs a gaze heatmap (B, 1, H, W), got None")
    return gaze


def _feature_shape(backbone: Backbone, resolution: int) -> tuple[int, int, int]:
    """(C, h, w) of `backbone.features` for a square RGB input, by a dry run in eval mode.

    Eval mode keeps the dry run from moving BatchNorm running statistics (ResNet), which
    would otherwise drift towards those of an all-zero image.
    """
    was_training = backbone.training
    backbone.eval()
    try:
        with torch.no_grad():
            fmap = backbone.features(torch.zeros(1, 3, resolution, resolution))
    finally:
        backbone.train(was_training)
    return int(fmap.shape[1]), int(fmap.shape[2]), int(fmap.shape[3])


class ChannelFusion(Fusion):
    """RGB plus gaze as a 4-channel input to the backbone.

    conv1 is widened to 4 input channels: the RGB filters are kept and the gaze channel's
    filters start as a copy of the red channel's, the usual way of adding an input channel to
    a (pretrained) CNN without disturbing its RGB response. Stride, padding and bias are kept.
    """

    uses_gaze = True
    requires = frozenset({CONV_STEM})

    def __init__(self, backbone: BackboneFactory, resolution: int):
        super().__init__()
        self.backbone = backbone(in_channels=3, resolution=resolution)
        old = self.backbone.first_conv
        if old.in_channels != 3 or old.groups != 1:
            raise ValueError(f"ChannelFusion needs a 3-channel, ungrouped conv1, got {old}")
        new = nn.Conv2d(
            4,
            old.out_channels,
            old.kernel_size,
            stride=old.stride,
            padding=old.padding,
            dilation=old.dilation,
            bias=old.bias is not None,
            padding_mode=old.padding_mode,
        ).to(device=old.weight.device, dtype=old.weight.dtype)
        with torch.no_grad():
            new.weight[:, :3].copy_(old.weight)
            new.weight[:, 3:].copy_(old.weight[:, :1])  # red channel's filters
            if old.bias is not None:
                new.bias.copy_(old.bias)
        self.backbone.replace_first_conv(new)
        self.out_dim = self.backbone.out_dim

    def forward(self, rgb: torch.Tensor, gaze: torch.Tensor | None = None) -> torch.Tensor:
        gaze = _require_gaze(self, gaze).to(rgb.dtype)
        return self.backbone(torch.cat([rgb, gaze], dim=1))


class BottleneckFusion(Fusion):
    """Cross-attention from gaze to the RGB backbone's last feature map.

    The RGB backbone runs up to its last feature map (C, h, w); a light gaze encoder (three
    stride-2 convs, then adaptive average pooling to h x w) turns the heatmap into one token
    per cell. Queries come from the gaze tokens, keys and values from the RGB tokens, and
    attention is scaled dot-product with softmax (Vaswani et al. 2017). The attended tokens
    are mean-pooled and projected to `out_dim` (+ReLU).

    A learned positional embedding (one per cell) is added to queries and keys so that a gaze
    token can select RGB tokens by location, not only by content; `positional=False` drops it.
    """

    uses_gaze = True
    requires = frozenset({SPATIAL})

    @classmethod
    def validate_config(cls, cfg: DictConfig) -> None:
        for key in ("gaze_channels", "attn_dim", "num_heads", "out_dim"):
            require_int(cfg, f"fusion.{key}", minimum=1)
        if cfg.fusion.attn_dim % cfg.fusion.num_heads:
            raise ConfigError(
                f"fusion.attn_dim={cfg.fusion.attn_dim}: must be divisible by "
                f"fusion.num_heads={cfg.fusion.num_heads}"
            )

    def __init__(
        self,
        backbone: BackboneFactory,
        resolution: int,
        gaze_channels: int = 32,
        attn_dim: int = 64,
        num_heads: int = 1,
        out_dim: int = 256,
        positional: bool = True,
    ):
        super().__init__()
        if attn_dim % num_heads:
            raise ValueError(f"attn_dim={attn_dim} must be divisible by num_heads={num_heads}")
        self.backbone = backbone(in_channels=3, resolution=resolution)
        rgb_channels, h, w = _feature_shape(self.backbone, resolution)
        if h * w == 1:  # softmax over one key is 1 whatever the query: the gaze would be ignored
            raise ConfigError(
                f"fusion=bottleneck: the backbone's last feature map is 1x1 at resolution "
                f"{resolution}, so attention has one cell to attend to and ignores the gaze; "
                "use a larger env.resolution"
            )
        self.num_heads = num_heads
        self.gaze_encoder = nn.Sequential(
            nn.Conv2d(1, 16, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(16, gaze_channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(gaze_channels, gaze_channels, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.AdaptiveAvgPool2d((h, w)),
        )
        self.query = nn.Linear(gaze_channels, attn_dim)
        self.key = nn.Linear(rgb_channels, attn_dim)
        self.value = nn.Linear(rgb_channels, attn_dim)
        self.position = nn.Parameter(torch.randn(1, h * w, attn_dim) * 0.02) if positional else None
        self.proj = nn.Sequential(nn.Linear(attn_dim, out_dim), nn.ReLU())
        self.out_dim = out_dim

    def _heads(self, tokens: torch.Tensor) -> torch.Tensor:
        b, n, d = tokens.shape
        return tokens.view(b, n, self.num_heads, d // self.num_heads).transpose(1, 2)

    def forward(self, rgb: torch.Tensor, gaze: torch.Tensor | None = None) -> torch.Tensor:
        gaze = _require_gaze(self, gaze).to(rgb.dtype)
        rgb_tokens = self.backbone.features(rgb).flatten(2).transpose(1, 2)  # (B, hw, C)
        gaze_tokens = self.gaze_encoder(gaze).flatten(2).transpose(1, 2)  # (B, hw, Cg)
        q, k, v = self.query(gaze_tokens), self.key(rgb_tokens), self.value(rgb_tokens)
        if self.position is not None:
            q, k = q + self.position, k + self.position
        attended = F.scaled_dot_product_attention(self._heads(q), self._heads(k), self._heads(v))
        attended = attended.transpose(1, 2).flatten(2)  # (B, hw, attn_dim)
        return self.proj(attended.mean(dim=1))


UPSAMPLE_MODES = ("nearest", "bilinear")


class WeightedFusion(Fusion):
    """Gaze as per-pixel weights on the RGB input.

    A gaze processor (conv 1->16->32, 3x3, ReLU; then 1x1 to 3 channels and a sigmoid) gives
    weights in (0, 1) per pixel and colour channel; the backbone sees weights * rgb.

    `processor_stride` runs the processor on the heatmap average-pooled by that factor and
    upsamples its weights (`upsample`: nearest or bilinear). At stride 1 (the seed's form) the
    two 3x3 convs at full resolution cost several times NatureCNN itself; a gaze heatmap is a
    Gaussian-blurred map with no detail at the 4-pixel scale, so stride 4 keeps the weights
    (almost) unchanged at 1/16 of the cost. `processor_channels` sets the widths of the two
    3x3 convs.

    Fast path: with nearest upsampling and a stride equal to that of a backbone's conv1 that
    sees raw input (NatureCNN: 8x8, stride 4), the weights are constant on exactly the blocks
    conv1 strides over, and conv1(weights * rgb) is computed by `blockconv.block_weighted_conv`:
    the same numbers (to float rounding) and gradients, without the full-resolution input
    gradient of conv1 that otherwise dominates a PPO update (see `models/blockconv.py`).
    """

    uses_gaze = True

    @classmethod
    def validate_config(cls, cfg: DictConfig) -> None:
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

    def __init__(
        self,
        backbone: BackboneFactory,
        resolution: int,
        processor_channels: Sequence[int] = (16, 32),
        processor_stride: int = 1,
        upsample: str = "bilinear",  # what runs recorded before `upsample` existed used
    ):
        super().__init__()
        c1, c2 = (int(c) for c in processor_channels)
        if int(processor_stride) < 1:
            raise ValueError(f"fusion.processor_stride={processor_stride}: must be an integer >= 1")
        if upsample not in UPSAMPLE_MODES:
            raise ValueError(f"fusion.upsample={upsample!r}: must be one of {UPSAMPLE_MODES}")
        self.stride = int(processor_stride)
        self.upsample = upsample
        self.resolution = int(resolution)
        self.backbone = backbone(in_channels=3, resolution=resolution)
        self.gaze_processor = nn.Sequential(
            nn.Conv2d(1, c1, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(c1, c2, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(c2, 3, 1),
            nn.Sigmoid(),
        )
        self.out_dim = self.backbone.out_dim
        self.fused_first_conv = (
            upsample == "nearest"
            and isinstance(self.backbone, ConvStemBackbone)
            and self.backbone.raw_first_conv
            and block_weighting_fits(self.backbone.first_conv, self.stride, resolution)
        )

    def pooled_weights(self, gaze: torch.Tensor) -> torch.Tensor:
        """The processor's weights at 1/stride resolution, (B, 3, H/stride, W/stride)."""
        if self.stride == 1:
            return self.gaze_processor(gaze)
        return self.gaze_processor(F.avg_pool2d(gaze, self.stride, ceil_mode=True))

    def weights(self, gaze: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
        """Per-pixel weights (B, 3, *size): what multiplies the RGB input."""
        w = self.pooled_weights(gaze)
        if self.stride == 1:
            return w
        if self.upsample == "nearest":
            # Block-constant weights (repeat, then crop any ceil-mode overhang).
            w = w.repeat_interleave(self.stride, dim=2).repeat_interleave(self.stride, dim=3)
            return w[..., : size[0], : size[1]]
        return F.interpolate(w, size=size, mode="bilinear", align_corners=False)

    def forward(self, rgb: torch.Tensor, gaze: torch.Tensor | None = None) -> torch.Tensor:
        gaze = _require_gaze(self, gaze).to(rgb.dtype)
        if self.fused_first_conv and rgb.shape[-2:] == (self.resolution, self.resolution):
            h = block_weighted_conv(rgb, self.pooled_weights(gaze), self.backbone.first_conv)
            return self.backbone.pool(self.backbone.features_after_first_conv(h))
        return self.backbone(self.weights(gaze, tuple(rgb.shape[-2:])) * rgb)
