"""Fusion modules: shapes, gradients into gaze-side parameters, and channel fusion's conv1 init."""

from __future__ import annotations

import functools

import pytest
import torch
from hydra.utils import get_class, instantiate
from omegaconf import OmegaConf

from gazebench.models.backbones import SPATIAL, NatureCNN, ResNetBackbone
from gazebench.models.fusion import (
    BottleneckFusion,
    ChannelFusion,
    NoFusion,
    WeightedFusion,
)
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.paths import CONF_DIR

nature_cnn = functools.partial(NatureCNN, out_dim=64)
resnet18 = functools.partial(ResNetBackbone, arch="resnet18", weights=None)

# Every fusion and backbone that conf/ offers, so that a new YAML file is tested as it lands.
FUSION_CONFS = {p.stem: OmegaConf.load(p) for p in sorted((CONF_DIR / "fusion").glob("*.yaml"))}
BACKBONE_CONFS = {p.stem: OmegaConf.load(p) for p in sorted((CONF_DIR / "backbone").glob("*.yaml"))}
FUSION_CLASSES = {name: get_class(c._target_) for name, c in FUSION_CONFS.items()}
GAZE_FUSIONS = [cls for cls in FUSION_CLASSES.values() if cls.uses_gaze]
# (backbone factory from conf/, resolution), each backbone at a small and the default size


def _one_cell(backbone, resolution: int) -> bool:
    """Whether the backbone maps a `resolution` input to a 1x1 feature map."""
    probe = backbone(in_channels=3, resolution=resolution).eval()
    return probe.features(torch.zeros(1, 3, resolution, resolution)).shape[-2:].numel() == 1


def _factory(conf):
    """A backbone YAML as its partial, without the keys that say how the policy uses it."""
    return instantiate({k: v for k, v in conf.items() if k != "frozen"})


# The small CNNs at a small and the default size; the ImageNet-sized nets (tested one by one
# in test_backbones.py) at the small size only, where a fusion's build and pass are quick.
_SMALL = ("nature_cnn", "impala", "resnet18")
# backbone=onnx is frozen-only, so no fusion takes it (tests/test_onnx.py runs it).
_SIZES = [
    (name, _factory(c), get_class(c._target_), r)
    for name, c in BACKBONE_CONFS.items()
    if name not in ("onnx", "timm")  # a file; any model (tests/test_backbones.py)
    for r in ((32, 84) if name in _SMALL else (32,))
]


def _param(name: str, b, r: int):
    """A case; those of the ImageNet-sized nets take seconds each, so `make test-slow` runs them."""
    marks = () if name in _SMALL else (pytest.mark.slow,)
    return pytest.param(b, r, id=f"{name}-{r}", marks=marks)


BACKBONES = [_param(name, b, r) for name, b, _, r in _SIZES]
# A bottleneck on a one-cell feature map is refused (its attention could not use the gaze):
# tested on its own below, left out of the cases that build the fusion.
# (The ImageNet-sized nets reduce by 32, so at 32 px their maps are all one cell: they are not
# built here at collection, and bottleneck is not built on them.)
ONE_CELL = [
    pytest.param(b, r, id=f"{name}-{r}")
    for name, b, cls, r in _SIZES
    if name in _SMALL and SPATIAL in cls.capabilities and _one_cell(b, r)
]


def _buildable(fusion_name: str) -> list:
    """The backbone cases a fusion builds on: those with the capabilities it requires (the
    others are refused at config time, test_backbones.py), and no one-cell bottleneck."""
    fusion = FUSION_CLASSES[fusion_name]
    return [
        _param(name, b, r)
        for name, b, cls, r in _SIZES
        if fusion.requires <= cls.capabilities
        and not (fusion is BottleneckFusion and (name not in _SMALL or _one_cell(b, r)))
    ]


FUSION_CASES = [
    pytest.param(f, *p.values, id=f"{f}-{p.id}", marks=p.marks)
    for f in sorted(FUSION_CONFS)
    for p in _buildable(f)
]
# The gradient check on the small CNNs only: the ImageNet-sized nets' output shapes are
# checked above, and their gradients in tests/test_backbones.py.
GAZE_CASES = [
    pytest.param(
        FUSION_CLASSES[f], *p.values, id=f"{FUSION_CLASSES[f].__name__}-{p.id}", marks=p.marks
    )
    for f in sorted(FUSION_CONFS)
    if FUSION_CLASSES[f].uses_gaze
    for p in _buildable(f)
    if p.id.split("-")[0] in _SMALL
]


def test_conf_offers_the_fusions_and_backbones_of_the_papers():
    assert {"none", "channel", "bottleneck", "weighted"} <= set(FUSION_CONFS)
    assert {"nature_cnn", "resnet18"} <= set(BACKBONE_CONFS)


@pytest.mark.parametrize("backbone,resolution", ONE_CELL)
def test_bottleneck_refuses_a_one_cell_feature_map(backbone, resolution):
    with pytest.raises(ConfigError, match="1x1 at resolution"):
        BottleneckFusion(backbone=backbone, resolution=resolution)


def test_some_backbone_size_has_one_cell():  # so the refusal above is exercised
    assert ONE_CELL


def _batch(resolution: int, n: int = 2) -> tuple[torch.Tensor, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    rgb = torch.rand(n, 3, resolution, resolution, generator=g)
    gaze = torch.rand(n, 1, resolution, resolution, generator=g)
    return rgb, gaze


@pytest.mark.parametrize("fusion_name,backbone,resolution", FUSION_CASES)
def test_output_shape(fusion_name, backbone, resolution):
    """Each fusion of conf/ with its YAML defaults on each backbone: the feature size is the
    fusion's own `out_dim` where it has one (bottleneck), else the backbone's."""
    torch.manual_seed(0)
    fusion = instantiate(FUSION_CONFS[fusion_name])(backbone=backbone, resolution=resolution)
    rgb, gaze = _batch(resolution)
    out = fusion(rgb, gaze)
    expected = FUSION_CONFS[fusion_name].get("out_dim", fusion.backbone.out_dim)
    assert fusion.out_dim == expected
    assert out.shape == (2, expected)
    assert torch.isfinite(out).all()


def test_uses_gaze_flags():
    assert FUSION_CLASSES["none"] is NoFusion and NoFusion.uses_gaze is False
    assert set(GAZE_FUSIONS) == {ChannelFusion, BottleneckFusion, WeightedFusion}


def _gaze_side_grad(fusion) -> torch.Tensor:
    if isinstance(fusion, ChannelFusion):
        return fusion.backbone.first_conv.weight.grad[:, 3]
    if isinstance(fusion, BottleneckFusion):
        return torch.cat([p.grad.flatten() for p in fusion.gaze_encoder.parameters()])
    return torch.cat([p.grad.flatten() for p in fusion.gaze_processor.parameters()])


@pytest.mark.parametrize("fusion_cls,backbone,resolution", GAZE_CASES)
def test_gradient_reaches_gaze_side(fusion_cls, backbone, resolution):
    torch.manual_seed(0)
    fusion = fusion_cls(backbone=backbone, resolution=resolution)
    rgb, gaze = _batch(resolution)
    out = fusion(rgb, gaze)
    # A random projection, not a sum: a sum over a LayerNorm'd output (ConvNeXt's) is constant.
    (out * torch.randn(out.shape, generator=torch.Generator().manual_seed(1))).sum().backward()
    grad = _gaze_side_grad(fusion)
    assert torch.isfinite(grad).all()
    assert grad.abs().sum() > 0


@pytest.mark.parametrize(
    "backbone,resolution",
    [pytest.param(nature_cnn, 32, id="nature_cnn"), pytest.param(resnet18, 64, id="resnet18")],
)
def test_channel_fusion_conv1_keeps_rgb_and_copies_red(backbone, resolution):
    torch.manual_seed(3)
    fusion = ChannelFusion(backbone=backbone, resolution=resolution)
    torch.manual_seed(3)
    reference = backbone(in_channels=3, resolution=resolution)
    conv1, ref = fusion.backbone.first_conv, reference.first_conv
    assert conv1.in_channels == 4 and fusion.backbone.in_channels == 4
    assert torch.equal(conv1.weight[:, :3], ref.weight)
    assert torch.equal(conv1.weight[:, 3], ref.weight[:, 0])
    assert (conv1.stride, conv1.padding, conv1.bias is None) == (
        ref.stride,
        ref.padding,
        ref.bias is None,
    )
    if ref.bias is not None:
        assert torch.equal(conv1.bias, ref.bias)


def test_channel_fusion_with_zero_gaze_matches_rgb_backbone():
    # With gaze = 0 the 4th channel contributes nothing, so the output is the RGB backbone's.
    torch.manual_seed(5)
    fusion = ChannelFusion(backbone=nature_cnn, resolution=32)
    torch.manual_seed(5)
    reference = nature_cnn(in_channels=3, resolution=32)
    rgb, _ = _batch(32)
    zero = torch.zeros(2, 1, 32, 32)
    torch.testing.assert_close(fusion(rgb, zero), reference(rgb))
    assert not torch.allclose(fusion(rgb, torch.ones(2, 1, 32, 32)), reference(rgb))


def test_weighted_fusion_output_depends_on_gaze():
    torch.manual_seed(0)
    fusion = WeightedFusion(backbone=nature_cnn, resolution=32)
    rgb, _ = _batch(32)
    out0 = fusion(rgb, torch.zeros(2, 1, 32, 32))
    out1 = fusion(rgb, torch.ones(2, 1, 32, 32))
    assert not torch.allclose(out0, out1)
    slim = WeightedFusion(backbone=nature_cnn, resolution=32, processor_channels=(4, 8))
    assert slim.gaze_processor[2].out_channels == 8
    assert slim(rgb, torch.ones(2, 1, 32, 32)).shape == (2, 64)


def test_bottleneck_output_depends_on_where_gaze_is():
    torch.manual_seed(0)
    fusion = BottleneckFusion(backbone=nature_cnn, resolution=84)
    rgb, _ = _batch(84)
    left, right = torch.zeros(2, 1, 84, 84), torch.zeros(2, 1, 84, 84)
    left[..., :, :20], right[..., :, -20:] = 1.0, 1.0
    assert not torch.allclose(fusion(rgb, left), fusion(rgb, right))


def test_bottleneck_dry_run_leaves_batchnorm_statistics_alone():
    torch.manual_seed(0)
    fusion = BottleneckFusion(backbone=resnet18, resolution=64)
    bn = fusion.backbone.stem[1]
    assert torch.equal(bn.running_mean, torch.zeros_like(bn.running_mean))
    assert int(bn.num_batches_tracked) == 0
    assert fusion.training


@pytest.mark.parametrize("fusion_cls", GAZE_FUSIONS)
def test_gaze_fusions_refuse_missing_gaze(fusion_cls):
    fusion = fusion_cls(backbone=nature_cnn, resolution=32)
    with pytest.raises(ValueError, match="needs a gaze heatmap"):
        fusion(torch.rand(1, 3, 32, 32), None)


@pytest.mark.parametrize("resolution", [32, 84])
@pytest.mark.parametrize("channels_last", [False, True])
def test_weighted_fusion_fused_conv1_matches_the_direct_form(resolution, channels_last):
    """The block-weighted conv1 gives the direct form's output and every gradient."""
    torch.manual_seed(0)
    fused = WeightedFusion(nature_cnn, resolution, processor_stride=4, upsample="nearest")
    assert fused.fused_first_conv
    direct = WeightedFusion(nature_cnn, resolution, processor_stride=4, upsample="nearest")
    direct.load_state_dict(fused.state_dict())
    direct.fused_first_conv = False
    rgb, gaze = _batch(resolution, n=3)
    if channels_last:
        fused, direct = (m.to(memory_format=torch.channels_last) for m in (fused, direct))
        rgb = rgb.contiguous(memory_format=torch.channels_last)
    out_fused, out_direct = fused(rgb, gaze), direct(rgb, gaze)
    # the direct form really is weights * rgb through the whole backbone
    torch.testing.assert_close(
        out_direct, direct.backbone(direct.weights(gaze, (resolution, resolution)) * rgb)
    )
    torch.testing.assert_close(out_fused, out_direct, rtol=1e-4, atol=1e-5)
    target = torch.randn_like(out_direct)
    grads_fused = torch.autograd.grad((out_fused * target).sum(), list(fused.parameters()))
    grads_direct = torch.autograd.grad((out_direct * target).sum(), list(direct.parameters()))
    names = [n for n, _ in fused.named_parameters()]
    for name, a, b in zip(names, grads_fused, grads_direct, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5, msg=name)
    assert any(
        n.startswith("gaze_processor") and g.abs().sum() > 0
        for n, g in zip(names, grads_fused, strict=True)
    )


def test_weighted_fusion_takes_the_fused_path_only_where_it_is_exact():
    assert WeightedFusion(nature_cnn, 84, processor_stride=4, upsample="nearest").fused_first_conv
    assert not WeightedFusion(nature_cnn, 84, processor_stride=1).fused_first_conv  # seed's form
    assert not WeightedFusion(nature_cnn, 84, processor_stride=2).fused_first_conv  # conv1 is /4
    assert not WeightedFusion(
        nature_cnn, 84, processor_stride=4, upsample="bilinear"
    ).fused_first_conv
    assert not WeightedFusion(
        nature_cnn, 90, processor_stride=4, upsample="nearest"
    ).fused_first_conv  # 90 % 4
    assert not WeightedFusion(
        resnet18, 64, processor_stride=4, upsample="nearest"
    ).fused_first_conv  # normalises first
    # the direct forms still run
    for fusion, res in (
        (WeightedFusion(nature_cnn, 90, processor_stride=4, upsample="nearest"), 90),
        (WeightedFusion(resnet18, 64, processor_stride=2), 64),
        (WeightedFusion(nature_cnn, 84, processor_stride=4, upsample="bilinear"), 84),
    ):
        rgb, gaze = _batch(res)
        assert fusion(rgb, gaze).shape[0] == 2


def test_nearest_weights_are_constant_on_conv1_blocks():
    fusion = WeightedFusion(nature_cnn, 32, processor_stride=4, upsample="nearest")
    _, gaze = _batch(32)
    w = fusion.weights(gaze, (32, 32))
    blocks = w.reshape(2, 3, 8, 4, 8, 4)
    assert torch.equal(blocks, blocks[:, :, :, :1, :, :1].expand_as(blocks))


@pytest.mark.parametrize("backbone,resolution", [(nature_cnn, 32), (resnet18, 64)])
def test_features_after_first_conv_continue_features(backbone, resolution):
    torch.manual_seed(0)
    net = backbone(in_channels=3, resolution=resolution).eval()
    rgb, _ = _batch(resolution)
    x = rgb if net.raw_first_conv else net.normalise(rgb)
    torch.testing.assert_close(net.features_after_first_conv(net.first_conv(x)), net.features(rgb))
