"""Box observations (Peek-a-bot): a frozen detector's boxes, or the env's own, as a flat vector.

Every box backbone gives the top `top_k` boxes of a frame, highest score first, each as
(x, y, w, h, score, class one-hot): the top-left corner and the size as fractions of the
frame's width and height, the score in (0, 1], and a one-hot over the backbone's classes
(COCO's 91 torchvision indices for the detectors, `PART_KINDS` for the oracle). Slots without
a box are zero, so a frame with no detection at all is the zero vector: `blind` says which
frames those are, and eval reports their share of the steps as `blindness`, the failure mode
the paper names for detectors.

- `fasterrcnn_mobilenet_v3`, `retinanet_resnet50`: torchvision's detectors, frozen (their
  boxes are not differentiable), run at the frame's own size (no internal resize), with the
  score threshold, class-wise NMS and top-K of their own post-processing (torchvision's
  `batched_nms`). Weights: null (random init), `COCO_V1` (torchvision's, from the hub cache or a
  download) or a local state-dict file.
- `oracle_boxes`: the boxes of the objects visible in the frame, taken from the env's
  segmentation (`segmentation`, each pixel's part kind): one box per connected region of one
  kind, largest first, score 1. It is the upper bound no detector has, and tells "the detector
  failed" from "the policy failed".
"""

from __future__ import annotations

import logging

import cv2
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from gazebench.envs.part_kinds import KIND_CODE, PART_KINDS
from gazebench.models.backbones.base import Backbone, Resolution, frame_hw, register
from gazebench.models.backbones.weights import RANDOM, check_weights, load_weights
from gazebench.runtime.errors import ConfigError

log = logging.getLogger(__name__)
BOX_FIELDS = 5  # x, y, w, h, score; then the class one-hot
COCO_CLASSES = 91  # torchvision's COCO category indices (0 = background, some N/A)
# torchvision builder -> the keyword names of its score threshold, NMS IoU and top-K
_FASTER_RCNN_KEYS = ("box_score_thresh", "box_nms_thresh", "box_detections_per_img")
_DETECTORS = {
    "fasterrcnn_mobilenet_v3_large_fpn": _FASTER_RCNN_KEYS,
    "fasterrcnn_mobilenet_v3_large_320_fpn": _FASTER_RCNN_KEYS,
    "retinanet_resnet50_fpn": ("score_thresh", "nms_thresh", "detections_per_img"),
}


def _detector_keys(arch: str) -> tuple[str, str, str]:
    if arch not in _DETECTORS:
        raise ConfigError(f"backbone.arch={arch!r}: must be one of {', '.join(_DETECTORS)}")
    return _DETECTORS[arch]


# Structure is not an object: the oracle boxes everything else it sees.
_NOT_OBJECTS = ("floor", "ceiling", "wall")


class BoxBackbone(Backbone):
    """Frames in, the top-K boxes as (B, top_k * (5 + num_classes)) out; always frozen."""

    #: the observation entry this backbone reads (`pixels` or the env's `segmentation`)
    input_key = "pixels"
    num_classes: int
    top_k: int

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        name = OmegaConf.select(cfg, "backbone.arch") or "oracle_boxes"
        if not OmegaConf.select(cfg, "backbone.frozen", default=False):
            raise ConfigError(
                f"backbone.frozen=false: {name} gives boxes, which carry no gradient to train "
                "it by; set backbone.frozen=true"
            )
        k = OmegaConf.select(cfg, "backbone.top_k")
        if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= 100:
            raise ConfigError(f"backbone.top_k={k!r}: must be an integer in [1, 100]")

    def _setup(self, num_classes: int, top_k: int) -> None:
        self.num_classes, self.top_k = int(num_classes), int(top_k)
        self.in_channels = 3
        self.out_dim = self.top_k * (BOX_FIELDS + self.num_classes)

    def encode(
        self,
        boxes: list[torch.Tensor],
        scores: list[torch.Tensor],
        labels: list[torch.Tensor],
        height: int,
        width: int,
    ) -> torch.Tensor:
        """Per frame: boxes (N, 4) xyxy in pixels, scores (N,), labels (N,) int -> the flat
        vector of its top-K boxes by score, zero-filled."""
        out = torch.zeros(len(boxes), self.top_k, BOX_FIELDS + self.num_classes)
        scale = torch.tensor([width, height, width, height], dtype=torch.float32)
        for i, (b, s, c) in enumerate(zip(boxes, scores, labels, strict=True)):
            order = torch.argsort(s.float().cpu(), descending=True, stable=True)[: self.top_k]
            n = len(order)
            if not n:
                continue
            xyxy = b.float().cpu()[order] / scale
            out[i, :n, 0:2] = xyxy[:, 0:2]
            out[i, :n, 2:4] = xyxy[:, 2:4] - xyxy[:, 0:2]
            out[i, :n, 4] = s.float().cpu()[order]
            out[i, torch.arange(n), BOX_FIELDS + c.long().cpu()[order]] = 1.0
        return out.flatten(1)

    def blind(self, features: torch.Tensor) -> torch.Tensor:
        """(B,) bool: frames without any box (every score slot zero)."""
        slots = features.reshape(*features.shape[:-1], self.top_k, BOX_FIELDS + self.num_classes)
        return ~(slots[..., 4] > 0).any(dim=-1)


@register("fasterrcnn_mobilenet_v3", "retinanet_resnet50")
class DetectorBackbone(BoxBackbone):
    """A torchvision detector, frozen, in eval mode: its post-processed boxes."""

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        super().check_config(cfg)
        arch = OmegaConf.select(cfg, "backbone.arch")
        _detector_keys(arch)
        for key, low, high in (("score_threshold", 0.0, 1.0), ("nms_iou", 0.0, 1.0)):
            v = OmegaConf.select(cfg, f"backbone.{key}")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not low <= v <= high:
                raise ConfigError(f"backbone.{key}={v!r}: must be a number in [{low}, {high}]")
        check_weights(OmegaConf.select(cfg, "backbone.weights"), arch, arch)

    def __init__(
        self,
        arch: str = "fasterrcnn_mobilenet_v3_large_fpn",
        in_channels: int = 3,
        resolution: Resolution = 224,
        weights: str | None = None,
        top_k: int = 10,
        score_threshold: float = 0.3,
        nms_iou: float = 0.5,
    ):
        super().__init__()
        from torchvision.models import detection

        self.height, self.width = frame_hw(resolution)
        score_key, nms_key, top_key = _detector_keys(arch)
        # At the frame's own size: torchvision's transform would resize to 800 px otherwise.
        self.net = getattr(detection, arch)(
            weights=None,
            weights_backbone=None,
            num_classes=COCO_CLASSES,
            min_size=min(self.height, self.width),
            max_size=max(self.height, self.width),
            **{score_key: float(score_threshold), nms_key: float(nms_iou), top_key: int(top_k)},
        )
        self.weights_source = load_weights(self.net, weights, arch, torchvision_arch=arch)
        self.net.eval()
        self._setup(COCO_CLASSES, top_k)

    def train(self, mode: bool = True) -> DetectorBackbone:
        # torchvision's detectors need targets in train mode; frozen, this one never trains.
        return super().train(False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        dets = self.net(list(x[:, :3]))
        feats = self.encode(
            [d["boxes"] for d in dets],
            [d["scores"] for d in dets],
            [d["labels"] for d in dets],
            int(x.shape[-2]),
            int(x.shape[-1]),
        )
        return feats.to(x.device)


@register("oracle_boxes")
class OracleBoxes(BoxBackbone):
    """Boxes of the visible objects from the env's part-kind segmentation: one per connected
    region (8-connectivity) of one kind of at least `min_pixels` pixels, largest first."""

    input_key = "segmentation"

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        super().check_config(cfg)
        m = OmegaConf.select(cfg, "backbone.min_pixels")
        if not isinstance(m, int) or isinstance(m, bool) or m < 1:
            raise ConfigError(f"backbone.min_pixels={m!r}: must be a positive integer")

    def __init__(
        self,
        in_channels: int = 3,
        resolution: Resolution = 84,
        top_k: int = 10,
        min_pixels: int = 4,
        weights: str | None = None,
    ):
        """`weights`: the oracle has none. A value is accepted, so that one `backbone.weights`
        override can serve a grid of detectors and the oracle, and the log says it is unused."""
        super().__init__()
        if weights not in RANDOM:
            log.info(
                "oracle_boxes: no weights (it reads the env's segmentation); %s unused", weights
            )
        self.weights_source = "none (the env's segmentation)"
        self.min_pixels = int(min_pixels)
        self.object_codes = [KIND_CODE[k] for k in PART_KINDS if k not in _NOT_OBJECTS]
        self._setup(len(PART_KINDS), top_k)

    def forward(self, segmentation: torch.Tensor) -> torch.Tensor:
        """(B, H, W) int part-kind codes (`gazebench.envs.part_kinds`) -> (B, out_dim)."""
        seg = segmentation.detach().cpu().numpy()
        height, width = seg.shape[-2:]
        boxes, scores, labels = [], [], []
        for frame in seg:
            found: list[tuple[int, int, int, int, int, int]] = []  # area, code, x, y, w, h
            for code in self.object_codes:
                mask = (frame == code).astype(np.uint8)
                if not mask.any():
                    continue
                n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
                for x, y, w, h, area in stats[1:n]:
                    if area >= self.min_pixels:
                        found.append((int(area), code, int(x), int(y), int(w), int(h)))
            found.sort(key=lambda f: (-f[0], f[1], f[3], f[2]))  # largest first, then stable
            b = torch.tensor(
                [[x, y, x + w, y + h] for _, _, x, y, w, h in found], dtype=torch.float32
            )
            boxes.append(b.reshape(-1, 4))
            scores.append(torch.ones(len(found)))  # the encoder's stable sort keeps this order
            labels.append(torch.tensor([c for _, c, *_ in found], dtype=torch.long))
        return self.encode(boxes, scores, labels, int(height), int(width)).to(segmentation.device)
