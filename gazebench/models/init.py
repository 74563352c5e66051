"""Layer initialisation: the one home for it (CleanRL copies `layer_init` into 17 files)."""

from __future__ import annotations

import math

import torch.nn as nn


def orthogonal_(layer: nn.Module, gain: float = math.sqrt(2), bias: float = 0.0) -> nn.Module:
    """Orthogonal weights and constant bias, the PPO default (Engstrom et al. 2020, §3)."""
    nn.init.orthogonal_(layer.weight, gain)
    if getattr(layer, "bias", None) is not None:
        nn.init.constant_(layer.bias, bias)
    return layer
