"""Backbones built from torchvision's architectures (ImageNet-normalised input).

ResNet18/34/50, ConvNeXt-T, EfficientNet-B0 and SwinV2-T have a conv stem and a last
feature map; ViT-B/16 and DINO's ViT-S/16 give their class token, and have neither.
SwAV's and DINO's weights come from the authors' files (`backbone.weights=<file>`).
"""

from __future__ import annotations

import torch
import torch.nn as nn
from omegaconf import DictConfig, OmegaConf

from gazebench.models.backbones.base import (
    Backbone,
    ConvStemBackbone,
    Normalise,
    frame_hw,
    register,
)
from gazebench.models.backbones.weights import check_weights, load_weights
from gazebench.runtime.errors import ConfigError

# ImageNet statistics, the normalisation torchvision's weights (and DINO's, SwAV's) expect.
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
_RESNETS = ("resnet18", "resnet34", "resnet50")


def _require_arch(arch: str, allowed: tuple[str, ...]) -> str:
    if arch not in allowed:
        raise ConfigError(f"backbone.arch={arch!r}: must be one of {', '.join(allowed)}")
    return arch


def _torchvision_net(arch: str, allowed: tuple[str, ...]) -> nn.Module:
    """torchvision's `arch`, random init (weights are loaded by `load_weights`)."""
    import torchvision

    return getattr(torchvision.models, _require_arch(arch, allowed))(weights=None)


def _arch_of(cfg: DictConfig, allowed: tuple[str, ...], torchvision: bool = True) -> str:
    """`backbone.arch`, checked, after checking that `backbone.weights` can be loaded."""
    arch = _require_arch(OmegaConf.select(cfg, "backbone.arch"), allowed)
    check_weights(OmegaConf.select(cfg, "backbone.weights"), arch, arch if torchvision else None)
    return arch


@register(*_RESNETS)
class ResNetBackbone(ConvStemBackbone):
    """A torchvision ResNet up to global average pooling (the classifier is dropped)."""

    mean, std = IMAGENET_MEAN, IMAGENET_STD
    _remap = None
    _torchvision = True

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        _arch_of(cfg, _RESNETS)

    def __init__(
        self,
        arch: str = "resnet18",
        in_channels: int = 3,
        resolution: int = 224,
        weights: str | None = None,
    ):
        super().__init__()
        net = _torchvision_net(arch, _RESNETS)
        self.weights_source = load_weights(
            net,
            weights,
            self._name(arch),
            torchvision_arch=arch if self._torchvision else None,
            remap=self._remap,
            ignore=("fc.",),
        )
        self.normalise = Normalise(self.mean, self.std)
        self.stem = nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool)
        self.layers = nn.Sequential(net.layer1, net.layer2, net.layer3, net.layer4)
        self.in_channels = in_channels
        self.out_dim = net.fc.in_features

    def _name(self, arch: str) -> str:
        return arch

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(self.stem(self.normalise(x)))

    def features_after_first_conv(self, h: torch.Tensor) -> torch.Tensor:
        return self.layers(self.stem[1:](h))

    def pool(self, fmap: torch.Tensor) -> torch.Tensor:
        return fmap.mean(dim=(2, 3))

    @property
    def first_conv(self) -> nn.Conv2d:
        return self.stem[0]

    def replace_first_conv(self, conv: nn.Conv2d) -> None:
        self.stem[0] = conv
        self.in_channels = conv.in_channels


def _swav_remap(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """SwAV's training checkpoint (DistributedDataParallel's `module.` prefix, a projection
    head and prototypes) as torchvision ResNet50 keys; the hub's release has none of those."""
    out = {}
    for k, v in state.items():
        k = k.removeprefix("module.")
        if not k.startswith(("projection_head", "prototypes")):
            out[k] = v
    return out


@register("swav_resnet50")
class SwAVResNet50(ResNetBackbone):
    """ResNet50 with SwAV's self-supervised weights (Caron et al. 2020), from the authors'
    file (e.g. swav_800ep_pretrain.pth.tar from dl.fbaipublicfiles.com/deepcluster/)."""

    _remap = staticmethod(_swav_remap)
    _torchvision = False

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        _arch_of(cfg, ("resnet50",), torchvision=False)

    def __init__(self, arch: str = "resnet50", **kwargs):
        super().__init__(arch="resnet50", **kwargs)

    def _name(self, arch: str) -> str:
        return "swav_resnet50"


_STAGED = ("convnext_tiny", "efficientnet_b0", "swin_v2_t")


@register(*_STAGED)
class StagedBackbone(ConvStemBackbone):
    """ConvNeXt-T, EfficientNet-B0 or SwinV2-T: torchvision's `features` stages (the first
    one opening with the stem Conv2d), then the architecture's own pooling, without the
    classifier. SwinV2's stages are channels-last; its final norm and a permute give the
    (B, C, h, w) feature map."""

    mean, std = IMAGENET_MEAN, IMAGENET_STD

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        _arch_of(cfg, _STAGED)

    def __init__(
        self,
        arch: str = "convnext_tiny",
        in_channels: int = 3,
        resolution: int = 224,
        weights: str | None = None,
    ):
        super().__init__()
        net = _torchvision_net(arch, _STAGED)
        head = {
            "convnext_tiny": "classifier.2.",
            "efficientnet_b0": "classifier.",
            "swin_v2_t": "head.",
        }
        self.weights_source = load_weights(
            net, weights, arch, torchvision_arch=arch, ignore=(head[arch],)
        )
        self.arch, self.in_channels = arch, in_channels
        self.normalise = Normalise(self.mean, self.std)
        self.stages = net.features
        if arch == "convnext_tiny":
            self.head_norm = net.classifier[0]  # LayerNorm2d before pooling's flatten
            self.out_dim = net.classifier[2].in_features
        elif arch == "efficientnet_b0":
            self.head_norm = nn.Identity()
            self.out_dim = net.classifier[1].in_features
        else:
            self.head_norm = nn.Identity()
            self.final_norm = net.norm  # over channels-last features, then permuted to NCHW
            self.out_dim = net.head.in_features

    def _finish(self, h: torch.Tensor) -> torch.Tensor:
        for layer in list(self.stages[0])[1:]:  # the stem after its conv (norm, activation)
            h = layer(h)
        h = self.stages[1:](h)
        if self.arch == "swin_v2_t":
            h = self.final_norm(h).permute(0, 3, 1, 2)
        return h

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self._finish(self.first_conv(self.normalise(x)))

    def features_after_first_conv(self, h: torch.Tensor) -> torch.Tensor:
        return self._finish(h)

    def pool(self, fmap: torch.Tensor) -> torch.Tensor:
        if self.arch == "convnext_tiny":  # torchvision: avgpool, then LayerNorm2d, flatten
            return self.head_norm(fmap.mean(dim=(2, 3), keepdim=True)).flatten(1)
        return fmap.mean(dim=(2, 3))

    @property
    def first_conv(self) -> nn.Conv2d:
        return self.stages[0][0]

    def replace_first_conv(self, conv: nn.Conv2d) -> None:
        self.stages[0][0] = conv
        self.in_channels = conv.in_channels


def _check_patches(cfg: DictConfig, patch: int = 16) -> None:
    res = OmegaConf.select(cfg, "env.resolution")
    name = OmegaConf.select(cfg, "backbone.arch") or "the ViT"
    w, h = (OmegaConf.select(cfg, f"env.{k}") or res for k in ("width", "height"))
    if w != h:
        raise ConfigError(
            f"env.width={w}, env.height={h}: {name}'s position embedding is square; use square "
            "frames (env.width=env.height, or env.resolution alone)"
        )
    res = w
    if isinstance(res, int) and res % patch:
        raise ConfigError(
            f"env.resolution={res}: {name} cuts the frame into {patch}x{patch} patches; use a "
            f"multiple of {patch} (224 for pretrained weights, as trained)"
        )


class _ViT(Backbone):
    """A torchvision VisionTransformer's class token: (B, 3, H, W) -> (B, hidden_dim).
    Weights trained at another image size get their position embedding interpolated
    (torchvision's `interpolate_embeddings`)."""

    mean, std = IMAGENET_MEAN, IMAGENET_STD

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        _check_patches(cfg)
        arch = str(OmegaConf.select(cfg, "backbone.arch"))
        check_weights(
            OmegaConf.select(cfg, "backbone.weights"), arch, arch if arch == "vit_b_16" else None
        )

    def _build(self, resolution: int, weights, name: str, tv_arch: str | None, remap, **vit):
        from torchvision.models.vision_transformer import VisionTransformer, interpolate_embeddings

        h, w = frame_hw(resolution)
        if h != w:
            raise ConfigError(f"env.width={w}, env.height={h}: {name} needs square frames")
        resolution = h
        if resolution % 16:
            raise ConfigError(f"env.resolution={resolution}: {name} needs a multiple of 16")
        self.net = VisionTransformer(image_size=resolution, patch_size=16, **vit)

        def fit(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
            state = remap(state) if remap is not None else state
            pos = state.get("encoder.pos_embedding")
            if pos is not None and pos.shape != self.net.encoder.pos_embedding.shape:
                state = interpolate_embeddings(resolution, 16, dict(state))
            return state

        self.weights_source = load_weights(
            self.net, weights, name, torchvision_arch=tv_arch, remap=fit, ignore=("heads.",)
        )
        self.normalise = Normalise(self.mean, self.std)
        self.in_channels, self.out_dim = 3, int(vit["hidden_dim"])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        tokens = self.net._process_input(self.normalise(x))
        cls = self.net.class_token.expand(tokens.shape[0], -1, -1)
        return self.net.encoder(torch.cat([cls, tokens], dim=1))[:, 0]


@register("vit_b_16")
class ViTBackbone(_ViT):
    """ViT-B/16 (Dosovitskiy et al. 2021), torchvision's."""

    def __init__(
        self,
        arch: str = "vit_b_16",
        in_channels: int = 3,
        resolution: int = 224,
        weights: str | None = None,
    ):
        super().__init__()
        self._build(
            resolution,
            weights,
            "vit_b_16",
            "vit_b_16",
            None,
            num_layers=12,
            num_heads=12,
            hidden_dim=768,
            mlp_dim=3072,
        )


def dino_to_torchvision(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """DINO's released ViT keys (timm's layout: blocks.N.attn.qkv, ...) as torchvision's
    VisionTransformer keys. The qkv projection is stacked q, k, v in both."""
    if "class_token" in state:  # already torchvision's
        return state
    out: dict[str, torch.Tensor] = {}
    for k, v in state.items():
        k = k.removeprefix("module.").removeprefix("backbone.")
        if k == "cls_token":
            out["class_token"] = v
        elif k == "pos_embed":
            out["encoder.pos_embedding"] = v
        elif k.startswith("patch_embed.proj."):
            out["conv_proj." + k.rsplit(".", 1)[1]] = v
        elif k.startswith("norm."):
            out["encoder.ln." + k.split(".", 1)[1]] = v
        elif k.startswith("blocks."):
            _, i, rest = k.split(".", 2)
            layer = f"encoder.layers.encoder_layer_{i}."
            rest = (
                rest.replace("norm1.", "ln_1.")
                .replace("norm2.", "ln_2.")
                .replace("attn.qkv.weight", "self_attention.in_proj_weight")
                .replace("attn.qkv.bias", "self_attention.in_proj_bias")
                .replace("attn.proj.", "self_attention.out_proj.")
                .replace("mlp.fc1.", "mlp.0.")
                .replace("mlp.fc2.", "mlp.3.")
            )
            out[layer + rest] = v
        else:
            out[k] = v  # a head or anything else: reported as unexpected unless ignored
    return out


@register("dino_vits16")
class DinoViT(_ViT):
    """DINO's self-supervised ViT-S/16 (Caron et al. 2021): 12 layers, 6 heads, width 384,
    weights from the authors' file (dino_deitsmall16_pretrain.pth from
    dl.fbaipublicfiles.com/dino/), read in their layout or torchvision's."""

    def __init__(
        self,
        arch: str = "dino_vits16",
        in_channels: int = 3,
        resolution: int = 224,
        weights: str | None = None,
    ):
        super().__init__()
        self._build(
            resolution,
            weights,
            "dino_vits16",
            None,
            dino_to_torchvision,
            num_layers=12,
            num_heads=6,
            hidden_dim=384,
            mlp_dim=1536,
        )
