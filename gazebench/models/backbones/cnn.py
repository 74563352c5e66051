"""Small CNNs trained from scratch: NatureCNN (the CPU default) and the IMPALA ResNet."""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from omegaconf import DictConfig

from gazebench.models.backbones.base import (
    ConvStemBackbone,
    Resolution,
    config_frame_hw,
    frame_hw,
    register,
)
from gazebench.models.init import orthogonal_
from gazebench.runtime.errors import ConfigError


@register("nature_cnn")
class NatureCNN(ConvStemBackbone):
    """The DQN/PPO Atari encoder (Mnih et al. 2015): conv 32@8/4, 64@4/2, 64@3/1, FC 512.

    Below 36 px the last conv is padded so tiny test frames (32x32) still give a feature map.
    """

    raw_first_conv = True
    # the least frame side its 8/4 and 4/2 convolutions leave a map for (the last one padded)
    MIN_SIDE = 20

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        h, w = config_frame_hw(cfg)
        if min(h, w) < cls.MIN_SIDE:
            size = f"env.resolution={h}" if h == w else f"env.height={h}, env.width={w}"
            raise ConfigError(
                f"{size}: backbone=nature_cnn needs frames of at least {cls.MIN_SIDE} px a side "
                "(its 8/4 and 4/2 convolutions)"
            )

    def __init__(self, in_channels: int = 3, resolution: Resolution = 84, out_dim: int = 512):
        super().__init__()
        self.in_channels, self.out_dim = in_channels, out_dim
        h, w = frame_hw(resolution)
        pad3 = 1 if min(h, w) < 36 else 0
        self.conv = nn.Sequential(
            orthogonal_(nn.Conv2d(in_channels, 32, 8, stride=4)),
            nn.ReLU(),
            orthogonal_(nn.Conv2d(32, 64, 4, stride=2)),
            nn.ReLU(),
            orthogonal_(nn.Conv2d(64, 64, 3, stride=1, padding=pad3)),
            nn.ReLU(),
        )
        with torch.no_grad():
            n = self.conv(torch.zeros(1, in_channels, h, w)).numel()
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


class _Residual(nn.Module):
    def __init__(self, channels: int):
        super().__init__()
        self.conv0 = nn.Conv2d(channels, channels, 3, padding=1)
        self.conv1 = nn.Conv2d(channels, channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.conv1(F.relu(self.conv0(F.relu(x))))


@register("impala")
class ImpalaCNN(ConvStemBackbone):
    """The IMPALA ResNet (Espeholt et al. 2018, Fig. 3): per stack a 3x3 conv, a 3x3 max-pool
    of stride 2 and two residual blocks, with 16, 32, 32 channels; then ReLU and FC 256."""

    raw_first_conv = True

    def __init__(
        self,
        in_channels: int = 3,
        resolution: Resolution = 84,
        channels: tuple[int, ...] = (16, 32, 32),
        out_dim: int = 256,
    ):
        super().__init__()
        self.in_channels, self.out_dim = in_channels, out_dim
        stacks: list[nn.Module] = []
        prev = in_channels
        for c in channels:
            stacks.append(
                nn.Sequential(
                    nn.Conv2d(prev, c, 3, padding=1),
                    nn.MaxPool2d(3, stride=2, padding=1),
                    _Residual(c),
                    _Residual(c),
                )
            )
            prev = c
        self.stacks = nn.Sequential(*stacks)
        with torch.no_grad():
            n = self.features(torch.zeros(1, in_channels, *frame_hw(resolution))).numel()
        self.fc = nn.Sequential(nn.Flatten(), orthogonal_(nn.Linear(n, out_dim)), nn.ReLU())

    def features(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.stacks(x))

    def features_after_first_conv(self, h: torch.Tensor) -> torch.Tensor:
        return F.relu(self.stacks[1:](self.stacks[0][1:](h)))

    def pool(self, fmap: torch.Tensor) -> torch.Tensor:
        return self.fc(fmap)

    @property
    def first_conv(self) -> nn.Conv2d:
        return self.stacks[0][0]

    def replace_first_conv(self, conv: nn.Conv2d) -> None:
        self.stacks[0][0] = conv
        self.in_channels = conv.in_channels
