"""Image backbones: image(s) in, feature vector out (the interface: `base.py`).

Adding a backbone: one class (in `cnn.py`, `torchvision_nets.py` or a new module imported
here), registered under its config name, and one `conf/backbone/<name>.yaml`.
"""

from gazebench.models.backbones.base import (
    BACKBONES,
    CAPABILITY_NAMES,
    CONV_STEM,
    SPATIAL,
    Backbone,
    ConvStemBackbone,
    Normalise,
    Resolution,
    SpatialBackbone,
    frame_hw,
    register,
    supporting,
)
from gazebench.models.backbones.cnn import ImpalaCNN, NatureCNN
from gazebench.models.backbones.detectors import BoxBackbone, DetectorBackbone, OracleBoxes
from gazebench.models.backbones.onnx import OnnxBackbone
from gazebench.models.backbones.timm_nets import TimmBackbone
from gazebench.models.backbones.torchvision_nets import (
    DinoViT,
    ResNetBackbone,
    StagedBackbone,
    SwAVResNet50,
    ViTBackbone,
)
from gazebench.models.backbones.weights import load_weights

__all__ = [
    "BACKBONES",
    "CAPABILITY_NAMES",
    "CONV_STEM",
    "SPATIAL",
    "Backbone",
    "BoxBackbone",
    "ConvStemBackbone",
    "DetectorBackbone",
    "DinoViT",
    "ImpalaCNN",
    "NatureCNN",
    "Normalise",
    "Resolution",
    "OnnxBackbone",
    "OracleBoxes",
    "ResNetBackbone",
    "SpatialBackbone",
    "StagedBackbone",
    "SwAVResNet50",
    "TimmBackbone",
    "ViTBackbone",
    "frame_hw",
    "load_weights",
    "register",
    "supporting",
]
