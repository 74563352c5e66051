"""Gaze models: image heatmap regressors (train-gaze on SALICON-format data) and the Atari
temporal gaze nets (AGIL, T-Gaze).

- `ResNetHeatmap`, `FastHeatmap` (kind "image"): rgb (B, 3, H, W), uint8 or float in [0, 1],
  to a heatmap (B, 1, H, W) in [0, 1] (sigmoid), trained with MSE (the seed's) or KL.
- `AGILGazeNet`, `TGaze` (kind "atari"): stacked frames (B, 4, 84, 84), with flow and saliency
  for their other branches, to log-probabilities over pixels (a spatial log-softmax), trained
  with KL against the sum-normalised gaze map; T-Gaze also predicts easy / hard.

`to_checkpoint` / `from_checkpoint` store and rebuild any of them with no config: the dict
holds the model's name, its constructor arguments and its state dict (a run's `gaze.pt`).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
import torch.nn as nn
import torch.nn.functional as F

from gazebench.models.backbones import ResNetBackbone
from gazebench.runtime.checkpoint import safe_globals
from gazebench.runtime.errors import CheckpointError, ConfigError

CHECKPOINT_FORMAT = "gazebench.gaze_model"
CHECKPOINT_VERSION = 1
IMAGE_KIND, ATARI_KIND = "image", "atari"
# Output bias of the sigmoid heatmap models starts at logit(0.1), about the mean of a
# max-normalised fixation map: the "prior" init of Lin et al. 2017 (§4.1). From 0.5 the
# mostly-zero targets drive every pixel into the sigmoid's flat tail and training stalls.
HEATMAP_PRIOR = 0.1


def as_unit_float(x: torch.Tensor) -> torch.Tensor:
    """uint8 images to float in [0, 1]; float input is taken to be in [0, 1] already."""
    return x.float().div_(255.0) if x.dtype == torch.uint8 else x.float()


def _nhwc(x: torch.Tensor) -> torch.Tensor:
    """float32 channels-last: oneDNN's convolutions and deconvolutions (their backward above
    all) then skip a layout reorder per layer (6-14% of a T-Gaze / AGIL gaze-net step at 84 px)."""
    return x.float().contiguous(memory_format=torch.channels_last)


def spatial_log_softmax(logits: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) logits to log-probabilities that sum (after exp) to 1 over the H x W pixels."""
    b, c, h, w = logits.shape
    return F.log_softmax(logits.reshape(b, c * h * w), dim=1).view(b, c, h, w)


def _prior_bias_(conv: nn.Conv2d, prior: float = HEATMAP_PRIOR) -> nn.Conv2d:
    nn.init.constant_(conv.bias, -math.log((1.0 - prior) / prior))
    return conv


class GazeModel(nn.Module):
    """Base of the gaze models: a registry name, a kind, and the kwargs that rebuild it."""

    model_name: str
    kind: str
    init_kwargs: dict[str, Any]
    # What a config is checked against (tasks/train_gaze.validate), so that a new model says
    # it here, once: the smallest input it takes, and whether it has a difficulty head
    # (T-Gaze's hard-state classifier, which smote= and the difficulty.* keys train).
    min_resolution: int = 8
    has_difficulty: bool = False


# --- image heatmap models -------------------------------------------------------------------


DECODER_STRIDES = (4, 2)  # FastHeatmap's output strides
RESNET_DECODERS = ("plain", "unet")  # ResNetHeatmap's heads
PRIORS = ("none", "learned", "gated")  # the image heatmap models' `prior`
PRIOR_GRID = 16  # the learned prior's cells per side, resized to the output's size
PRIOR_WEIGHT = 0.1  # its mixing weight at initialisation


class LearnedPrior(nn.Module):
    """An image-independent map mixed into a heatmap: `(1 - w) * heat + w * prior`.

    A small fully convolutional net sees only a patch around each pixel, so it cannot draw a
    map that depends on where in the frame a pixel is, such as the central fixation bias
    (Tatler 2007): on a view of a blank wall the kitchen observer's density is a centred
    Gaussian, FastHeatmap's map a flat square. DeepGaze adds a centre-bias log-density to its
    readout for the same reason (Kummerer et al. 2016). Here the prior is a learned
    PRIOR_GRID x PRIOR_GRID map (a sigmoid of free logits, flat at first), bilinearly resized
    to the output's size, and w a learned weight (PRIOR_WEIGHT at first), so any fixed bias is
    learned from the data rather than assumed. The mix is a mixture of densities, as the
    observer's is, and stays in [0, 1].

    `gate_channels` (prior="gated") makes w depend on the image: its logit gains a linear
    function of the spatial mean and max of a feature map (zero at first). How much of the
    observer's mass the centre bias takes is a property of the whole frame (with the target in
    view its component takes 60% of the fixations; without it the rest are renormalised), which
    a net that sees patches cannot know at any one pixel.
    """

    def __init__(self, gate_channels: int | None = None) -> None:
        super().__init__()
        self.logits = nn.Parameter(torch.zeros(1, 1, PRIOR_GRID, PRIOR_GRID))
        self.mix = nn.Parameter(torch.tensor(math.log(PRIOR_WEIGHT / (1.0 - PRIOR_WEIGHT))))
        self.gate = None
        if gate_channels is not None:
            self.gate = nn.Linear(2 * gate_channels, 1)
            nn.init.zeros_(self.gate.weight)
            nn.init.zeros_(self.gate.bias)

    def forward(self, heat: torch.Tensor, features: torch.Tensor | None = None) -> torch.Tensor:
        prior = F.interpolate(
            torch.sigmoid(self.logits), size=heat.shape[-2:], mode="bilinear", align_corners=False
        )
        mix = self.mix
        if self.gate is not None:
            if features is None:
                raise ValueError("a gated prior needs the features its weight is computed from")
            pooled = torch.cat([features.mean(dim=(2, 3)), features.amax(dim=(2, 3))], dim=1)
            mix = mix + self.gate(pooled.float()).view(-1, 1, 1, 1)
        w = torch.sigmoid(mix)
        return (1.0 - w) * heat + w * prior.to(heat.dtype)


def _make_prior(prior: str, gate_channels: int) -> LearnedPrior | None:
    """The model's prior: None, a LearnedPrior, or one gated by `gate_channels` features."""
    if prior not in PRIORS:
        raise ConfigError(f"gaze_model.prior={prior!r}: must be one of {', '.join(PRIORS)}")
    if prior == "none":
        return None
    return LearnedPrior(gate_channels if prior == "gated" else None)


class ResNetHeatmap(GazeModel):
    """The seed's gaze model: a ResNet18 backbone, a regression head, a sigmoid heatmap.

    The head is a 3x3 conv on the last feature map (stride 32) and two x2 bilinear
    upsampling + conv stages, a 1x1 conv to one channel, then bilinear resizing to
    `out_resolution` (default: the input's size) and a sigmoid. `weights`: None (random init),
    a torchvision weight name such as IMAGENET1K_V1, or a torchvision-ResNet18 state-dict file.
    The seed used 224 x 224.

    `decoder="unet"` adds the backbone's stride-16, -8 and -4 maps to the head's upsampled ones
    (1x1 lateral convs, as in a U-Net or FPN) and ends at stride 4, not 8: averaged into 8x8
    cells the kitchen observer's density scores 0.832 AUC-Judd, into 4x4 0.850
    (docs/results/gaze).
    """

    model_name, kind = "resnet_heatmap", IMAGE_KIND
    min_resolution = 32

    def __init__(
        self,
        resolution: int = 224,
        weights: str | None = None,
        out_resolution: int | None = None,
        decoder: str = "plain",
        prior: str = "none",
    ):
        super().__init__()
        if decoder not in RESNET_DECODERS:
            raise ConfigError(
                f"gaze_model.decoder={decoder!r}: must be one of {', '.join(RESNET_DECODERS)}"
            )
        # weights only seed the backbone; a checkpoint's state dict holds the trained ones.
        self.init_kwargs = {
            "resolution": resolution,
            "weights": None,
            "out_resolution": out_resolution,
            "decoder": decoder,
            "prior": prior,
        }
        self.resolution, self.out_resolution = resolution, out_resolution
        try:
            self.backbone = ResNetBackbone("resnet18", 3, resolution, weights=weights)
        except ConfigError as e:
            # The backbone names its own config field; here the value came from model.weights.
            raise ConfigError(str(e).replace("backbone.weights", "gaze_model.weights", 1)) from e
        channels = self.backbone.out_dim
        self.prior = _make_prior(prior, channels)  # a gate reads the last feature map
        if decoder == "unet":
            self.head = None
            stages = [channels // 2**k for k in range(4)]  # layer4 .. layer1: 512 .. 64
            widths = (128, 64, 32, 32)
            self.top = nn.Sequential(nn.Conv2d(stages[0], widths[0], 3, padding=1), nn.ReLU())
            self.laterals = nn.ModuleList(
                nn.Conv2d(c, w, 1) for c, w in zip(stages[1:], widths[:3], strict=True)
            )
            self.refine = nn.ModuleList(
                nn.Sequential(nn.Conv2d(w, w_next, 3, padding=1), nn.ReLU())
                for w, w_next in zip(widths[:3], widths[1:], strict=True)
            )
            self.out = _prior_bias_(nn.Conv2d(widths[3], 1, 1))
            return
        self.head = nn.Sequential(
            nn.Conv2d(channels, 128, 3, padding=1),
            nn.ReLU(),
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(128, 64, 3, padding=1),
            nn.ReLU(),
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(64, 32, 3, padding=1),
            nn.ReLU(),
            _prior_bias_(nn.Conv2d(32, 1, 1)),
        )

    def _unet_logits(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The logits and the last (stride-32) feature map."""
        b = self.backbone
        maps = [b.stem(b.normalise(x))]
        for layer in b.layers:
            maps.append(layer(maps[-1]))
        d = self.top(maps[-1])
        for lateral, refine, fmap in zip(self.laterals, self.refine, maps[3:0:-1], strict=True):
            d = F.interpolate(d, size=fmap.shape[-2:], mode="bilinear", align_corners=False)
            d = refine(d + lateral(fmap))
        return self.out(d), maps[-1]

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        x = as_unit_float(rgb)
        if self.head is None:
            logits, features = self._unet_logits(x)
        else:
            features = self.backbone.features(x)
            logits = self.head(features)
        size = (self.out_resolution,) * 2 if self.out_resolution else tuple(x.shape[-2:])
        logits = F.interpolate(logits, size=size, mode="bilinear", align_corners=False)
        heat = torch.sigmoid(logits)
        return heat if self.prior is None else self.prior(heat, features)


class FastHeatmap(GazeModel):
    """A small encoder-decoder for CPU use inside the PPO loop.

    Three stride-2 3x3 convs (width, 2*width, 2*width channels: 84 -> 42 -> 21 -> 11 px), then
    the bottleneck is upsampled to the stride-4 map, added to it (a U-Net-style skip, which
    keeps localisation), fused by a 3x3 conv, reduced to one channel by a 1x1 conv, squashed
    by a sigmoid and resized bilinearly to the input's size. Target heatmaps are blurred
    fixations, smooth at stride 4, so predicting them there costs little accuracy.

    `decoder_stride=2` adds one more U-Net step: the fused stride-4 features are upsampled to
    the stride-2 map and added to a 1x1 projection of it, and the 1x1 output conv runs there;
    its logits are resized to the input's size before the sigmoid. A density sharper than
    stride 4 then fits: averaged into 4x4 cells, the kitchen observer's own density scores
    0.850 AUC-Judd against its fixations, 0.856 at full resolution (docs/results/gaze). It
    costs a 1x1 conv and a ReLU at stride 2 (about 8% more multiply-adds).

    `prior="learned"` mixes in a LearnedPrior (the centre bias the convs cannot draw), "gated"
    one whose weight the stride-8 features set per image. train-gaze's default since the
    seventeenth session is `width=24, decoder_stride=2, prior="learned"`
    (conf/gaze_model/fast_heatmap.yaml); the constructor's defaults are the network of before,
    which older checkpoints rebuild.
    """

    model_name, kind = "fast_heatmap", IMAGE_KIND
    min_resolution = 8

    def __init__(
        self, resolution: int = 84, width: int = 16, decoder_stride: int = 4, prior: str = "none"
    ):
        super().__init__()
        self.prior = _make_prior(prior, 2 * width)  # a gate reads the stride-8 features
        if decoder_stride not in DECODER_STRIDES:
            raise ConfigError(
                f"gaze_model.decoder_stride={decoder_stride!r}: must be one of "
                f"{', '.join(map(str, DECODER_STRIDES))}"
            )
        self.init_kwargs = {
            "resolution": resolution,
            "width": width,
            "decoder_stride": decoder_stride,
            "prior": prior,
        }
        self.resolution, self.decoder_stride = resolution, decoder_stride
        self.enc1 = nn.Sequential(nn.Conv2d(3, width, 3, stride=2, padding=1), nn.ReLU())
        self.enc2 = nn.Sequential(nn.Conv2d(width, 2 * width, 3, stride=2, padding=1), nn.ReLU())
        self.enc3 = nn.Sequential(
            nn.Conv2d(2 * width, 2 * width, 3, stride=2, padding=1), nn.ReLU()
        )
        self.fuse = nn.Sequential(nn.Conv2d(2 * width, width, 3, padding=1), nn.ReLU())
        self.lateral = nn.Conv2d(width, width, 1) if decoder_stride == 2 else None
        self.out = _prior_bias_(nn.Conv2d(width, 1, 1))

    def forward(self, rgb: torch.Tensor) -> torch.Tensor:
        # channels_last lets oneDNN skip layout reorders: about 10% faster on one CPU thread.
        x = as_unit_float(rgb).contiguous(memory_format=torch.channels_last)
        fine = self.enc1(x)
        skip = self.enc2(fine)
        deep = self.enc3(skip)
        up = F.interpolate(deep, size=skip.shape[-2:], mode="bilinear", align_corners=False)
        fused = self.fuse(up + skip)
        if self.lateral is None:
            heat = torch.sigmoid(self.out(fused))
            # Sigmoid before resizing: 16x fewer pixels, and a bilinear blend stays in [0, 1].
            heat = F.interpolate(heat, size=x.shape[-2:], mode="bilinear", align_corners=False)
        else:
            up = F.interpolate(fused, size=fine.shape[-2:], mode="bilinear", align_corners=False)
            logits = self.out(F.relu(up + self.lateral(fine)))
            # Logits resized, then squashed: the map keeps the sharpness of its stride-2 logits.
            logits = F.interpolate(logits, size=x.shape[-2:], mode="bilinear", align_corners=False)
            heat = torch.sigmoid(logits)
        return heat if self.prior is None else self.prior(heat, deep)


# --- Atari gaze nets ------------------------------------------------------------------------

AGIL_CHANNELS = 64  # channels of the AGIL encoder's last feature map


def _maybe_dropout(p: float) -> list[nn.Module]:
    return [nn.Dropout(p)] if p > 0 else []


def agil_encoder(in_channels: int, dropout: float = 0.0) -> nn.Sequential:
    """AGIL's encoder (Zhang et al. 2018), the Nature-DQN convs: 32@8/4, 64@4/2, 64@3/1, ReLU.

    84 x 84 -> 20 -> 9 -> 7 x 7. Optional dropout after each layer.
    """
    return nn.Sequential(
        nn.Conv2d(in_channels, 32, 8, stride=4),
        nn.ReLU(),
        *_maybe_dropout(dropout),
        nn.Conv2d(32, 64, 4, stride=2),
        nn.ReLU(),
        *_maybe_dropout(dropout),
        nn.Conv2d(64, AGIL_CHANNELS, 3, stride=1),
        nn.ReLU(),
        *_maybe_dropout(dropout),
    )


def agil_decoder(in_channels: int = AGIL_CHANNELS, dropout: float = 0.0) -> nn.Sequential:
    """The encoder mirrored with transposed convs, 7 -> 9 -> 20 -> 84 px, to one logit map."""
    return nn.Sequential(
        nn.ConvTranspose2d(in_channels, 64, 3, stride=1),
        nn.ReLU(),
        *_maybe_dropout(dropout),
        nn.ConvTranspose2d(64, 32, 4, stride=2),
        nn.ReLU(),
        *_maybe_dropout(dropout),
        nn.ConvTranspose2d(32, 1, 8, stride=4),
    )


def _logits_to_log_probs(logits: torch.Tensor, size: Sequence[int]) -> torch.Tensor:
    # The mirrored decoder lands exactly on 84 px; other input sizes are resized to match.
    if tuple(logits.shape[-2:]) != tuple(size):
        logits = F.interpolate(logits, size=tuple(size), mode="bilinear", align_corners=False)
    return spatial_log_softmax(logits)


class AGILGazeNet(GazeModel):
    """AGIL's gaze network, built as the TAGIL reference code's gaze baseline builds it.

    Up to three branches read 4 stacked frames (B, in_frames, H, W), Farnebäck flow
    (B, flow_channels, H, W) and Itti-Koch saliency (B, saliency_channels, H, W). Each is an AGIL
    encoder (32@8/4, 64@4/2, 64@3/1) and its mirrored decoder to one logit map; the branches'
    maps are averaged, then a spatial softmax gives log-probabilities (B, 1, H, W). Trained
    with KL only against the sum-normalised gaze map (`gaze.losses.kl_loss`).

    flow_channels = saliency_channels = 0 is AGIL's original frames-only net (Zhang et al.
    2018); conf/model/agil.yaml builds all three branches, as TAGIL's baseline does.
    """

    model_name, kind = "agil", ATARI_KIND
    min_resolution = 36

    def __init__(
        self,
        in_frames: int = 4,
        dropout: float = 0.0,
        flow_channels: int = 0,
        saliency_channels: int = 0,
    ):
        super().__init__()
        self.init_kwargs = {
            "in_frames": in_frames,
            "dropout": dropout,
            "flow_channels": flow_channels,
            "saliency_channels": saliency_channels,
        }
        # The frame branch keeps the names of the frames-only net, so its checkpoints load.
        self.encoder = agil_encoder(in_frames, dropout)
        self.decoder = agil_decoder(AGIL_CHANNELS, dropout)
        self.flow_branch = _encoder_decoder(flow_channels, dropout)
        self.saliency_branch = _encoder_decoder(saliency_channels, dropout)

    def forward(
        self,
        frames: torch.Tensor,
        flow: torch.Tensor | None = None,
        saliency: torch.Tensor | None = None,
    ) -> torch.Tensor:
        x = _nhwc(as_unit_float(frames))
        maps = [self.decoder(self.encoder(x))]
        for branch, inp, name in (
            (self.flow_branch, flow, "flow"),
            (self.saliency_branch, saliency, "saliency"),
        ):
            if branch is not None:
                if inp is None:
                    raise ValueError(f"AGILGazeNet was built with a {name} branch; pass `{name}`")
                maps.append(branch(_nhwc(inp)))
        logits = maps[0] if len(maps) == 1 else torch.stack(maps).mean(dim=0)
        return _logits_to_log_probs(logits, x.shape[-2:])


def _encoder_decoder(channels: int, dropout: float) -> nn.Sequential | None:
    """An encoder-decoder branch of `channels` inputs, or None for a branch left out."""
    if not channels:
        return None
    return nn.Sequential(agil_encoder(channels, dropout), agil_decoder(AGIL_CHANNELS, dropout))


class TGaze(GazeModel):
    """T-Gaze: a temporal gaze net with a difficulty head (TAGIL).

    Three AGIL-style encoder branches read 4 stacked frames, Farnebäck optical flow and an
    Itti-Koch saliency map (a branch with 0 channels is left out, for ablations). Their 7 x 7
    feature maps are concatenated and mixed by a 1x1 conv (+ReLU) into combined features. The
    gaze head decodes them to a spatial log-softmax; the difficulty head average-pools them to
    a `difficulty_grid` x `difficulty_grid` map, flattens it and maps it through FC layers
    `difficulty_hidden` (ReLU + dropout) to 2 logits (easy, hard). L2 regularisation of the
    difficulty head is the optimiser's weight decay on that head's parameters: see
    `param_groups`.

    The grid keeps where things are: a state is hard in Atari when objects are in a certain
    place relative to each other (the ball low and far from the paddle), which a global mean
    (`difficulty_grid=0`, older checkpoints) averages away and the head then collapses to
    "easy". The TAGIL reference code flattens its branch maps for the same reason.

    forward returns (gaze_log_probs (B, 1, H, W), difficulty_logits (B, 2), features
    (B, feature_dim)), the pooled features being the difficulty head's input, where SMOTE
    oversamples hard states; `difficulty_from_features` runs the head on (resampled) features.
    """

    model_name, kind = "tgaze", ATARI_KIND
    min_resolution = 36
    has_difficulty = True

    def __init__(
        self,
        in_frames: int = 4,
        flow_channels: int = 2,
        saliency_channels: int = 1,
        difficulty_hidden: Sequence[int] = (128, 64),
        dropout: float = 0.3,
        encoder_dropout: float = 0.0,
        difficulty_grid: int = 0,
    ):
        super().__init__()
        self.init_kwargs = {
            "in_frames": in_frames,
            "flow_channels": flow_channels,
            "saliency_channels": saliency_channels,
            "difficulty_hidden": [int(h) for h in difficulty_hidden],
            "dropout": dropout,
            "encoder_dropout": encoder_dropout,
            "difficulty_grid": int(difficulty_grid),
        }
        self.frames_encoder = agil_encoder(in_frames, encoder_dropout)
        self.flow_encoder = agil_encoder(flow_channels, encoder_dropout) if flow_channels else None
        self.saliency_encoder = (
            agil_encoder(saliency_channels, encoder_dropout) if saliency_channels else None
        )
        branches = 1 + (flow_channels > 0) + (saliency_channels > 0)
        self.combine = nn.Sequential(
            nn.Conv2d(branches * AGIL_CHANNELS, AGIL_CHANNELS, 1), nn.ReLU()
        )
        self.gaze_decoder = agil_decoder(AGIL_CHANNELS, encoder_dropout)
        grid = int(difficulty_grid)
        self.difficulty_pool = nn.AdaptiveAvgPool2d(grid) if grid else None
        self.feature_dim = AGIL_CHANNELS * max(grid, 1) ** 2
        layers: list[nn.Module] = []
        width = self.feature_dim
        for hidden in self.init_kwargs["difficulty_hidden"]:
            layers += [nn.Linear(width, hidden), nn.ReLU(), *_maybe_dropout(dropout)]
            width = hidden
        layers.append(nn.Linear(width, 2))
        self.difficulty_head = nn.Sequential(*layers)

    def _branch(
        self, encoder: nn.Module | None, x: torch.Tensor | None, name: str
    ) -> torch.Tensor | None:
        if encoder is None:
            return None
        if x is None:
            raise ValueError(f"TGaze was built with a {name} branch; pass `{name}`")
        return encoder(_nhwc(x))

    def _combined(
        self, x: torch.Tensor, flow: torch.Tensor | None, saliency: torch.Tensor | None
    ) -> torch.Tensor:
        maps = [self.frames_encoder(_nhwc(x))]
        for encoder, inp, name in (
            (self.flow_encoder, flow, "flow"),
            (self.saliency_encoder, saliency, "saliency"),
        ):
            fmap = self._branch(encoder, inp, name)
            if fmap is not None:
                maps.append(fmap)
        return self.combine(torch.cat(maps, dim=1))

    def _pooled(self, combined: torch.Tensor) -> torch.Tensor:
        if self.difficulty_pool is None:
            return combined.mean(dim=(2, 3))
        return self.difficulty_pool(combined).flatten(1)

    def forward(
        self,
        frames: torch.Tensor,
        flow: torch.Tensor | None = None,
        saliency: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = as_unit_float(frames)
        combined = self._combined(x, flow, saliency)
        log_probs = _logits_to_log_probs(self.gaze_decoder(combined), x.shape[-2:])
        features = self._pooled(combined)
        return log_probs, self.difficulty_head(features), features

    def features(
        self,
        frames: torch.Tensor,
        flow: torch.Tensor | None = None,
        saliency: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The difficulty head's input (B, feature_dim), without decoding a gaze map."""
        return self._pooled(self._combined(as_unit_float(frames), flow, saliency))

    def difficulty_from_features(self, features: torch.Tensor) -> torch.Tensor:
        """Difficulty logits (B, 2) from pooled features, e.g. after SMOTE resampling."""
        return self.difficulty_head(features)

    def param_groups(self, difficulty_weight_decay: float) -> list[dict[str, Any]]:
        """Optimiser groups: the difficulty head with L2 weight decay, the rest without."""
        head = list(self.difficulty_head.parameters())
        head_ids = {id(p) for p in head}
        rest = [p for p in self.parameters() if id(p) not in head_ids]
        return [
            {"params": rest, "weight_decay": 0.0},
            {"params": head, "weight_decay": float(difficulty_weight_decay)},
        ]


# --- checkpoints ----------------------------------------------------------------------------

GAZE_MODELS: dict[str, type[GazeModel]] = {
    cls.model_name: cls for cls in (ResNetHeatmap, FastHeatmap, AGILGazeNet, TGaze)
}


def to_checkpoint(model: GazeModel) -> dict[str, Any]:
    """Everything needed to rebuild `model` with no config: name, kind, kwargs, weights."""
    if not isinstance(model, GazeModel) or GAZE_MODELS.get(model.model_name) is not type(model):
        raise TypeError(f"not a registered gaze model: {type(model).__name__}")
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "model": model.model_name,
        "kind": model.kind,
        "kwargs": dict(model.init_kwargs),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
    }


def from_checkpoint(
    checkpoint: dict[str, Any] | str | os.PathLike, kind: str | None = None
) -> GazeModel:
    """Rebuild a gaze model from `to_checkpoint`'s dict or a file holding it, in eval mode.

    `kind` ("image" or "atari") refuses a checkpoint of the other kind. Every problem is a
    one-line `CheckpointError` naming the source.
    """
    source = "gaze checkpoint"
    if isinstance(checkpoint, (str, os.PathLike)):
        path = Path(checkpoint)
        source = str(path)
        if not path.is_file():
            raise CheckpointError(f"{source}: no such file")
        stat = path.stat()
        try:
            checkpoint = _read_file(str(path.resolve()), stat.st_mtime_ns, stat.st_size)
        except Exception as e:  # torch raises several types for a corrupt or foreign file
            raise CheckpointError(
                f"{source}: not a readable checkpoint ({type(e).__name__})"
            ) from e
    if not isinstance(checkpoint, dict) or checkpoint.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{source}: not a gaze-model checkpoint (write one with `gazebench train-gaze`)"
        )
    name = checkpoint.get("model")
    if name not in GAZE_MODELS:
        raise CheckpointError(
            f"{source}: unknown gaze model {name!r}; known: {', '.join(sorted(GAZE_MODELS))}"
        )
    cls = GAZE_MODELS[name]
    if kind is not None and cls.kind != kind:
        raise CheckpointError(
            f"{source}: holds a {cls.kind} gaze model ({name}), but a {kind} one is needed"
        )
    try:
        model = cls(**checkpoint.get("kwargs", {}))
        model.load_state_dict(checkpoint["state_dict"])
    except (TypeError, KeyError, RuntimeError) as e:
        detail = " ".join(str(e).split())[:200]
        raise CheckpointError(f"{source}: cannot rebuild {name}: {detail}") from e
    return model.eval()


@functools.lru_cache(maxsize=4)
def _read_file(path: str, mtime_ns: int, size: int) -> Any:
    """A gaze.pt read once per process for each version of the file (keyed by its mtime and
    size): train-ppo's pre-flight check, its env and a gaze reward all build their model from
    the one read. Models copy the tensors in `load_state_dict`, so sharing them is safe."""
    # epoch checkpoints also hold the trainer's RNG states (numpy arrays): checkpoint.py's
    # allow-list, and nothing more
    with torch.serialization.safe_globals(list(safe_globals())):
        return torch.load(path, map_location="cpu", weights_only=True)


__all__ = [
    "AGILGazeNet",
    "ATARI_KIND",
    "FastHeatmap",
    "GAZE_MODELS",
    "IMAGE_KIND",
    "ResNetHeatmap",
    "TGaze",
    "agil_decoder",
    "agil_encoder",
    "as_unit_float",
    "from_checkpoint",
    "spatial_log_softmax",
    "to_checkpoint",
]
