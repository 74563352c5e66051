"""Image backbones. Each maps a float image batch (B, C, H, W) in [0, 1] to a feature vector.

Every backbone exposes the same three things, so any fusion module works with any backbone:
- `features(x)`: the last feature map (B, C', h, w), used by bottleneck fusion;
- `pool(fmap)`: the feature map to a (B, out_dim) vector;
- `first_conv`: the input convolution, which channel fusion widens to 4 channels.

A backbone whose `first_conv` sees its input exactly as given (`raw_first_conv`) also offers
`features_after_first_conv(h)`, which weighted fusion uses to run conv1 in its own fused form.

Weights: random init by default (offline machines have no hub). A torchvision weight name
(e.g. `IMAGENET1K_V1`) is used when torchvision's cache or the network has it; a local file
(`.pt`/`.pth` state dict) is loaded directly.
"""

from __future__ import annotations

import abc
import logging
from pathlib import Path

import torch
import torch.nn as nn

from gazebench.models.init import orthogonal_
from gazebench.runtime.errors import ConfigError

log = logging.getLogger(__name__)

# ImageNet statistics, the normalisation torchvision's ResNet weights were trained with.
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


class Backbone(nn.Module, abc.ABC):
    in_channels: int
    out_dim: int
    #: True when `first_conv` is applied to the input as given (no normalisation before it).
    raw_first_conv: bool = False

    @abc.abstractmethod
    def features_after_first_conv(self, h: torch.Tensor) -> torch.Tensor:
        """The rest of `features`, from the output `h` of `first_conv` (of the input as given
        where `raw_first_conv`, of the normalised input otherwise)."""

    @abc.abstractmethod
    def features(self, x: torch.Tensor) -> torch.Tensor: ...

    @abc.abstractmethod
    def pool(self, fmap: torch.Tensor) -> torch.Tensor: ...

    @property
    @abc.abstractmethod
    def first_conv(self) -> nn.Conv2d: ...

    @abc.abstractmethod
    def replace_first_conv(self, conv: nn.Conv2d) -> None: ...

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pool(self.features(x))


class NatureCNN(Backbone):
    """The DQN/PPO Atari encoder (Mnih et al. 2015): conv 32@8/4, 64@4/2, 64@3/1, FC 512.

    Below 36 px the last conv is padded so tiny test frames (32x32) still give a feature map.
    """

    raw_first_conv = True

    def __init__(self, in_channels: int = 3, resolution: int = 84, out_dim: int = 512):
        super().__init__()
        self.in_channels, self.out_dim = in_channels, out_dim
        pad3 = 1 if resolution < 36 else 0
        self.conv = nn.Sequential(
            orthogonal_(nn.Conv2d(in_channels, 32, 8, stride=4)),
            nn.ReLU(),
            orthogonal_(nn.Conv2d(32, 64, 4, stride=2)),
            nn.ReLU(),
            orthogonal_(nn.Conv2d(64, 64, 3, stride=1, padding=pad3)),
            nn.ReLU(),
        )
        with torch.no_grad():
            n = self.conv(torch.zeros(1, in_channels, resolution, resolution)).numel()
        self.fc = nn.Sequential(nn.Flatten(), orthogonal_(nn.Linear(n, out_dim)), nn.ReLU())

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)

    def features_after_first_conv(self, h: torch.Tensor) -> torch.Tensor:
        return self.conv[1:](h)

    def pool(self, fmap: torch.Tensor) -> torch.Tensor:
        return self.fc(fmap)

    @property
    def first_conv(self) -> nn.Conv2d:
        return self.conv[0]

    def replace_first_conv(self, conv: nn.Conv2d) -> None:
        self.conv[0] = conv
        self.in_channels = conv.in_channels


_RESNETS = ("resnet18", "resnet34", "resnet50")


class ResNetBackbone(Backbone):
    """A torchvision ResNet up to global average pooling (the classifier is dropped)."""

    def __init__(
        self,
        arch: str = "resnet18",
        in_channels: int = 3,
        resolution: int = 224,
        weights: str | None = None,
        freeze: bool = False,
    ):
        super().__init__()
        import torchvision

        if arch not in _RESNETS:
            raise ConfigError(f"backbone.arch={arch!r}: must be one of {', '.join(_RESNETS)}")
        net = getattr(torchvision.models, arch)(weights=None)
        load_weights(net, weights, arch, field="backbone.weights")
        self.stem = nn.Sequential(net.conv1, net.bn1, net.relu, net.maxpool)
        self.layers = nn.Sequential(net.layer1, net.layer2, net.layer3, net.layer4)
        self.in_channels = in_channels
        self.out_dim = net.fc.in_features
        self.register_buffer(
            "mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False
        )
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        if freeze:
            for p in self.parameters():
                p.requires_grad_(False)

    def _normalise(self, x: torch.Tensor) -> torch.Tensor:
        # Only the RGB channels follow ImageNet statistics; extra channels (gaze) pass as they are.
        rgb = (x[:, :3] - self.mean) / self.std
        return rgb if x.shape[1] == 3 else torch.cat([rgb, x[:, 3:]], dim=1)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(self.stem(self._normalise(x)))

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


def load_weights(net: nn.Module, weights: str | None, arch: str, field: str) -> str:
    """Load `weights` into `net`; returns where they came from ("random init" when None)."""
    if weights in (None, "", "none", "random"):
        log.info("%s: random init (no weights given)", arch)
        return "random init"
    path = Path(str(weights)).expanduser()
    if path.suffix in (".pt", ".pth") or path.exists():
        if not path.is_file():
            raise ConfigError(f"{field}={weights}: no such file")
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as e:  # torch raises several types for a bad file
            raise ConfigError(
                f"{field}={weights}: not a readable state dict ({type(e).__name__})"
            ) from e
        state = state.get("state_dict", state) if isinstance(state, dict) else state
        missing, unexpected = net.load_state_dict(state, strict=False)
        if len(missing) == len(list(net.state_dict())):
            raise ConfigError(f"{field}={weights}: no parameter names match a {arch}")
        log.info(
            "%s: weights from %s (missing %d, unexpected %d)",
            arch,
            path,
            len(missing),
            len(unexpected),
        )
        return str(path)
    import torchvision

    try:
        spec = torchvision.models.get_weight(f"{_weights_enum(arch)}.{weights}")
    except (KeyError, ValueError, AttributeError) as e:
        raise ConfigError(
            f"{field}={weights!r}: not a local file nor a torchvision weight of {arch}"
        ) from e
    try:
        net.load_state_dict(spec.get_state_dict(progress=False))
    except Exception as e:  # offline: URLError/OSError from the hub download
        raise ConfigError(
            f"{field}={weights}: torchvision weights unavailable offline ({type(e).__name__}); "
            "pass a local state-dict file instead"
        ) from e
    log.info("%s: torchvision weights %s", arch, weights)
    return str(weights)


def _weights_enum(arch: str) -> str:
    return {
        "resnet18": "ResNet18_Weights",
        "resnet34": "ResNet34_Weights",
        "resnet50": "ResNet50_Weights",
    }[arch]
