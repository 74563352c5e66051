"""`backbone=onnx backbone.path=<file.onnx>`: any ONNX feature extractor, run by onnxruntime
(as Peek-a-bot runs its encoders in-engine through NNE). Frozen only: onnxruntime computes no
gradients, so it goes with `backbone.frozen=true`.

The model takes one float input (B, 3, H, W) in [0, 1] (normalise inside the model, or set
`backbone.mean`/`backbone.std`) and gives (B, D) features, or a map that is mean-pooled to
(B, D). D is read from the model.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf

from gazebench.models.backbones.base import Backbone, Normalise, Resolution, frame_hw, register
from gazebench.runtime.errors import ConfigError

log = logging.getLogger(__name__)


def onnxruntime_module():
    try:
        import onnxruntime
    except ImportError as e:
        raise ConfigError(
            "backbone=onnx needs onnxruntime: pip install 'gazebench[onnx]' (or onnxruntime)"
        ) from e
    return onnxruntime


def open_session(path: str | Path, field: str = "backbone.path") -> Any:
    """An onnxruntime CPU session of `path`; a missing or unreadable file is one line."""
    p = Path(str(path)).expanduser()
    if not p.is_file():
        raise ConfigError(f"{field}={path}: no such ONNX file")
    ort = onnxruntime_module()
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = max(1, torch.get_num_threads())
    try:
        return ort.InferenceSession(str(p), opts, providers=["CPUExecutionProvider"])
    except Exception as e:  # onnxruntime raises its own Fail/InvalidGraph types
        raise ConfigError(f"{field}={path}: not a readable ONNX model ({type(e).__name__})") from e


def _check_input(session: Any, path: str) -> None:
    inputs = session.get_inputs()
    if len(inputs) != 1:
        raise ConfigError(
            f"backbone.path={path}: an ONNX encoder takes one image input, this one takes "
            f"{len(inputs)} ({', '.join(i.name for i in inputs)})"
        )
    shape = inputs[0].shape
    if len(shape) != 4:
        raise ConfigError(
            f"backbone.path={path}: its input {inputs[0].name!r} has rank {len(shape)} "
            f"({shape}); an encoder takes images (batch, 3, height, width)"
        )
    if isinstance(shape[1], int) and shape[1] != 3:
        raise ConfigError(
            f"backbone.path={path}: its input {inputs[0].name!r} has {shape[1]} channels; "
            "the env gives RGB (3)"
        )
    if "float" not in inputs[0].type:
        raise ConfigError(
            f"backbone.path={path}: its input is {inputs[0].type}; an encoder takes float images"
        )


def file_digest(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@register("onnx")
class OnnxBackbone(Backbone):
    """An ONNX model as a frozen feature extractor (no parameters, no gradients)."""

    @classmethod
    def check_config(cls, cfg: DictConfig) -> None:
        path = OmegaConf.select(cfg, "backbone.path")
        if not path:
            raise ConfigError(
                "backbone.path: backbone=onnx needs the model file, backbone.path=<file.onnx>"
            )
        if not OmegaConf.select(cfg, "backbone.frozen", default=False):
            raise ConfigError(
                "backbone=onnx runs in onnxruntime, which computes no gradients: set "
                "backbone.frozen=true (the Peek-a-bot setting)"
            )
        _check_input(open_session(path), str(path))

    def __init__(
        self,
        path: str,
        in_channels: int = 3,
        resolution: Resolution = 224,
        mean: list[float] | None = None,
        std: list[float] | None = None,
    ):
        super().__init__()
        self.path = str(Path(str(path)).expanduser())
        self.session = open_session(self.path)
        _check_input(self.session, self.path)
        self.input_name = self.session.get_inputs()[0].name
        self.in_channels = in_channels
        self.normalise = Normalise(tuple(mean), tuple(std)) if mean is not None else None
        probe = self._run(torch.zeros(1, 3, *frame_hw(resolution)))
        self.out_dim = int(probe.shape[1])
        self.digest = file_digest(self.path)
        log.info("onnx: %s (sha256 %s), %d features", self.path, self.digest[:12], self.out_dim)

    def _run(self, x: torch.Tensor) -> torch.Tensor:
        if self.normalise is not None:
            x = self.normalise(x)
        arr = np.ascontiguousarray(x.detach().cpu().numpy(), dtype=np.float32)
        try:
            out = self.session.run(None, {self.input_name: arr})[0]
        except Exception as e:  # a shape the model does not take, among others
            raise ConfigError(
                f"backbone.path={self.path}: onnxruntime cannot run it on {tuple(arr.shape)} "
                f"frames ({type(e).__name__}: {' '.join(str(e).split())[:120]})"
            ) from e
        feats = torch.from_numpy(np.asarray(out, dtype=np.float32))
        if feats.dim() > 2:  # a feature map: mean over its spatial dims
            feats = feats.flatten(2).mean(-1)
        if feats.dim() != 2 or feats.shape[0] != x.shape[0]:
            raise ConfigError(
                f"backbone.path={self.path}: gives {tuple(out.shape)} for a batch of "
                f"{x.shape[0]}; an encoder gives (batch, features)"
            )
        return feats.to(x.device)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self._run(x)
