"""Imitation policies for Atari (`train-tagil imitation=bc|agil|tagil`) and their frozen gaze input.

All three share one shape, so an ablation changes one thing at a time:

- `bc`: the Nature-DQN conv tower on the 4-frame stack, FC 512, action logits.
- `agil`: two towers with their own weights, one on the raw stack and one on the stack times
  the predicted gaze map; their conv outputs are averaged, then FC 512 and the logits
  (AGIL, Zhang et al. 2018).
- `tagil`: AGIL plus the predicted probability that the state is hard, concatenated to the
  flattened features before FC 512 (TAGIL); its loss also weights hard states (algos/bc.py).

The conv tower is `gaze.models.agil_encoder` (32@8/4, 64@4/2, 64@3/1): the same layers as
NatureCNN, without NatureCNN's built-in FC, which AGIL needs after the averaging and TAGIL
after the concatenation.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn as nn

from gazebench.gaze.models import agil_encoder, as_unit_float

# Smallest input the conv tower (and the gaze nets' encoder) maps to a non-empty feature map.
MIN_RESOLUTION = 36


class ImitationPolicy(nn.Module):
    """Frames (B, in_frames, R, R) uint8 [+ gaze mask (B, 1, R, R) in [0, 1]] [+ P(hard) (B, 1)]
    -> action logits (B, n_actions)."""

    def __init__(
        self,
        in_frames: int,
        resolution: int,
        n_actions: int,
        gaze_stream: bool,
        difficulty_input: bool,
        hidden_dim: int,
        dropout: float,
    ):
        super().__init__()
        if resolution < MIN_RESOLUTION:
            raise ValueError(f"resolution must be >= {MIN_RESOLUTION} px, got {resolution}")
        self.gaze_stream, self.difficulty_input = bool(gaze_stream), bool(difficulty_input)
        self.raw_tower = agil_encoder(in_frames)
        self.gaze_tower = agil_encoder(in_frames) if self.gaze_stream else None
        with torch.no_grad():
            flat = self.raw_tower(torch.zeros(1, in_frames, resolution, resolution)).numel()
        self.head = nn.Sequential(
            nn.Linear(flat + int(self.difficulty_input), hidden_dim),
            nn.ReLU(),
            *([nn.Dropout(dropout)] if dropout > 0 else []),
            nn.Linear(hidden_dim, n_actions),
        )

    def forward(
        self,
        frames: torch.Tensor,
        gaze: torch.Tensor | None = None,
        p_hard: torch.Tensor | None = None,
    ) -> torch.Tensor:
        # channels_last: oneDNN's convolutions (their backward above all) skip layout reorders
        x = as_unit_float(frames).contiguous(memory_format=torch.channels_last)
        features = self.raw_tower(x)
        if self.gaze_tower is not None:
            if gaze is None:
                raise ValueError("this policy has a gaze stream; pass the predicted gaze mask")
            # AGIL averages the two streams' conv outputs (Zhang et al. 2018).
            features = 0.5 * (features + self.gaze_tower(x * gaze))
        features = features.flatten(1)
        if self.difficulty_input:
            if p_hard is None:
                raise ValueError("this policy reads the predicted difficulty; pass p_hard")
            features = torch.cat([features, p_hard.to(features.dtype)], dim=1)
        return self.head(features)


@dataclass
class GazeOutput:
    mask: torch.Tensor  # (B, 1, R, R) in [0, 1], peak 1
    p_hard: torch.Tensor | None  # (B, 1) P(hard) from T-Gaze's difficulty head, else None


def gaze_mask(log_probs: torch.Tensor) -> torch.Tensor:
    """A spatial log-softmax (B, 1, H, W) to a mask in [0, 1] whose peak is 1.

    The gaze nets' maps sum to 1 over ~7k pixels (84 x 84), so multiplying frames by them
    directly would shrink the gaze stream's input ~1e3-1e4-fold. Dividing by the per-frame
    maximum keeps the attended pixels at their brightness and needs no batch statistics, so a
    state's mask does not depend on the rest of its batch.
    """
    p = log_probs.exp()
    return p / p.amax(dim=(2, 3), keepdim=True).clamp_min(torch.finfo(p.dtype).tiny)


class GazePredictor:
    """A frozen Atari gaze net (AGIL or T-Gaze) that supplies the policy's gaze inputs.

    `needs_motion`: the net reads flow and saliency besides the frames (its other branches).
    `has_difficulty`: it predicts P(hard) (T-Gaze's difficulty head). `source`: where the
    weights came from (a gaze.pt path), for the record.
    """

    def __init__(self, model: nn.Module, source: str | None = None):
        self.source = source
        self.model = model.eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.has_difficulty = bool(model.has_difficulty)
        self.flow_channels = int(model.init_kwargs.get("flow_channels", 0))
        self.saliency_channels = int(model.init_kwargs.get("saliency_channels", 0))
        self.in_frames = int(model.init_kwargs["in_frames"])
        self.needs_motion = (self.flow_channels + self.saliency_channels) > 0

    def to(self, device: torch.device | str) -> GazePredictor:
        self.model.to(device)
        return self

    @torch.no_grad()
    def __call__(
        self,
        frames: torch.Tensor,
        flow: torch.Tensor | None = None,
        saliency: torch.Tensor | None = None,
    ) -> GazeOutput:
        flow = flow if self.flow_channels else None
        saliency = saliency if self.saliency_channels else None
        if not self.has_difficulty:
            return GazeOutput(gaze_mask(self.model(frames, flow, saliency)), None)
        log_probs, difficulty_logits, _ = self.model(frames, flow, saliency)
        p_hard = difficulty_logits.float().softmax(dim=1)[:, 1:2]
        return GazeOutput(gaze_mask(log_probs), p_hard)


__all__ = ["GazeOutput", "GazePredictor", "ImitationPolicy", "MIN_RESOLUTION", "gaze_mask"]
