"""Frozen pretrained features under PPO (Peek-a-bot): `backbone.frozen=true`.

The backbone is a fixed feature extractor, in eval mode (BatchNorm and dropout frozen) for
the whole run, run under `torch.inference_mode`. `algos/ppo_env` computes the features once
per env step, before the data enters the rollout buffer, which stores them in place of the
pixels, so PPO's epochs train only the heads. The extractor's weights go into the policy's
checkpoints with the heads (a random-init extractor is reproduced exactly on resume and in
eval).
"""

from __future__ import annotations

from typing import Any

import torch
import torch.nn as nn

from gazebench.models.backbones import Backbone

FEATURES_KEY = "features"


class FrozenFeatures(nn.Module):
    """uint8 HWC frames (any leading dims) -> float32 features (..., out_dim), never trained.

    A backbone that reads another observation entry (`input_key`: `oracle_boxes` reads the
    env's `segmentation`, (..., H, W)) gets that entry as it is."""

    def __init__(self, backbone: Backbone):
        super().__init__()
        self.backbone = backbone.requires_grad_(False)
        self.out_dim = int(backbone.out_dim)
        self.input_key = str(getattr(backbone, "input_key", "pixels"))
        self.train(False)

    def train(self, mode: bool = True) -> FrozenFeatures:
        """Stays in eval mode whatever a caller (PPO's update_mode) asks."""
        return super().train(False)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        # where the backbone's weights are (an ONNX backbone has none: it runs on the CPU)
        device = next(self.backbone.parameters(), pixels.new_empty(0)).device
        if self.input_key != "pixels":  # a per-pixel map (B..., H, W), not an image
            lead = pixels.shape[:-2]
            with torch.inference_mode():
                feats = self.backbone(pixels.reshape(-1, *pixels.shape[-2:]).to(device)).float()
            return feats.clone().reshape(*lead, -1).to(pixels.device)
        lead = pixels.shape[:-3]
        with torch.inference_mode():
            x = pixels.reshape(-1, *pixels.shape[-3:]).to(device).permute(0, 3, 1, 2)
            feats = self.backbone(x.float().div_(255.0)).float()
        # An inference tensor cannot be saved for the heads' backward pass: a normal copy.
        return feats.clone().reshape(*lead, -1).to(pixels.device)

    def blind(self, features: torch.Tensor) -> torch.Tensor | None:
        """(B,) bool, frames with no box at all, for a box backbone (detectors, oracle_boxes);
        None for feature extractors."""
        blind = getattr(self.backbone, "blind", None)
        return None if blind is None else blind(features)


def with_box_features(frozen: FrozenFeatures, obs: Any) -> Any:
    """A copy of the observation TensorDict `obs` with the box vector added as `features`;
    `blind` (the frames with no box) is set on `obs` itself, where eval counts blindness."""
    feats = frozen(obs[frozen.input_key])
    obs.set("blind", frozen.blind(feats).cpu())
    return obs.copy().set(FEATURES_KEY, feats)


class FeatureEncoder(nn.Module):
    """The policy's encoder on frozen features: they are its hidden input as they are."""

    def __init__(self, out_dim: int):
        super().__init__()
        self.out_dim = out_dim

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return features
