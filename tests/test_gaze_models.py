"""Gaze models: shapes and ranges, spatial softmax, checkpoint round trips, and learning."""

from __future__ import annotations

import pytest
import torch

from gazebench.gaze.losses import fixation_nll, kl_loss
from gazebench.gaze.models import (
    AGILGazeNet,
    FastHeatmap,
    LearnedPrior,
    ResNetHeatmap,
    TGaze,
    from_checkpoint,
    to_checkpoint,
)
from gazebench.runtime.errors import CheckpointError, ConfigError


def _rand(*shape: int, seed: int = 0) -> torch.Tensor:
    return torch.rand(*shape, generator=torch.Generator().manual_seed(seed))


def _with_random_prior(net: FastHeatmap | ResNetHeatmap) -> FastHeatmap | ResNetHeatmap:
    """The model with its learned prior moved off its (flat, deterministic) initialisation."""
    assert isinstance(net.prior, LearnedPrior)
    with torch.no_grad():
        net.prior.logits.copy_(_rand(*net.prior.logits.shape, seed=7) * 4 - 2)
        net.prior.mix.fill_(0.3)
        if net.prior.gate is not None:
            net.prior.gate.weight.copy_(_rand(*net.prior.gate.weight.shape, seed=8) - 0.5)
    return net


def _centre_density(r: int) -> torch.Tensor:
    """The kitchen observer's centre bias on an r x r frame: a Gaussian of sigma r / 4, sum 1."""
    yy, xx = torch.meshgrid(torch.arange(r) + 0.5, torch.arange(r) + 0.5, indexing="ij")
    centre = torch.exp(-((yy - r / 2) ** 2 + (xx - r / 2) ** 2) / (2 * (0.25 * r) ** 2))
    return centre / centre.sum()


def _tgaze_inputs(n: int = 2) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return _rand(n, 4, 84, 84), _rand(n, 2, 84, 84, seed=1) - 0.5, _rand(n, 1, 84, 84, seed=2)


@pytest.mark.parametrize(
    "model,resolution",
    [
        pytest.param(lambda: ResNetHeatmap(resolution=64), 64, id="resnet_heatmap"),
        pytest.param(
            lambda: ResNetHeatmap(resolution=84, decoder="unet"), 84, id="resnet_heatmap-unet"
        ),
        pytest.param(lambda: FastHeatmap(resolution=32, width=8), 32, id="fast_heatmap-32"),
        pytest.param(lambda: FastHeatmap(resolution=84), 84, id="fast_heatmap-84"),
        pytest.param(
            lambda: FastHeatmap(resolution=84, decoder_stride=2), 84, id="fast_heatmap-84-s2"
        ),
        pytest.param(
            lambda: FastHeatmap(resolution=30, width=8, decoder_stride=2), 30, id="fast-30-s2"
        ),
        pytest.param(
            lambda: _with_random_prior(FastHeatmap(resolution=30, width=8, prior="learned")),
            30,
            id="fast-30-prior",
        ),
        pytest.param(
            lambda: _with_random_prior(ResNetHeatmap(resolution=64, prior="learned")),
            64,
            id="resnet-prior",
        ),
        pytest.param(
            lambda: _with_random_prior(FastHeatmap(resolution=30, width=8, prior="gated")),
            30,
            id="fast-30-gated",
        ),
        pytest.param(
            lambda: _with_random_prior(ResNetHeatmap(resolution=64, decoder="unet", prior="gated")),
            64,
            id="resnet-unet-gated",
        ),
    ],
)
def test_image_models_give_a_unit_range_heatmap_at_input_size(model, resolution):
    torch.manual_seed(0)
    net = model().eval()
    rgb = _rand(2, 3, resolution, resolution)
    with torch.no_grad():
        out = net(rgb)
    assert out.shape == (2, 1, resolution, resolution)
    assert out.dtype == torch.float32
    assert float(out.min()) >= 0.0 and float(out.max()) <= 1.0
    # uint8 frames are scaled to [0, 1] the same way
    as_uint8 = (rgb * 255).round().to(torch.uint8)
    torch.testing.assert_close(net(as_uint8), net(as_uint8.float() / 255))


def test_fast_heatmap_decoder_stride_2_is_sharper_and_checked():
    # The stride-2 decoder's map can change from one pixel pair to the next; the stride-4 one
    # is a bilinear blend of 4-pixel cells. A target of one bright row in four (variance
    # 3/16) is beyond the stride-4 map: trained alike, it learns nothing; the finer map does.
    torch.manual_seed(0)
    rgb = torch.zeros(1, 3, 32, 32)
    rgb[..., ::4, :] = 1.0  # stripes of period 4 rows, at the stride-4 map's Nyquist limit
    target = rgb[:, :1].clone()
    fits = {}
    for stride in (4, 2):
        torch.manual_seed(0)
        net = FastHeatmap(resolution=32, width=8, decoder_stride=stride)
        opt = torch.optim.Adam(net.parameters(), lr=1e-2)
        for _ in range(150):
            loss = torch.nn.functional.mse_loss(net(rgb), target)
            opt.zero_grad()
            loss.backward()
            opt.step()
        fits[stride] = loss.item()
    assert fits[4] > 0.95 * 3 / 16
    assert fits[2] < 0.75 * fits[4]
    assert FastHeatmap(decoder_stride=2).init_kwargs["decoder_stride"] == 2
    with pytest.raises(ConfigError, match=r"gaze_model\.decoder_stride=3: must be one of 4, 2"):
        FastHeatmap(decoder_stride=3)


def test_learned_prior_draws_the_centre_bias_a_conv_net_cannot():
    # A view of a blank wall: every pixel looks the same, and the observer's density is its
    # centre bias, a Gaussian. A fully convolutional net sees only a patch of grey at each
    # pixel (and the zero padding near the border), so its map is flat inside; with a learned
    # prior the map can take the Gaussian's shape. The fixation NLL with the density itself as
    # fixation weights is the cross-entropy: its excess over the density's entropy is the
    # distance left, 0 at the optimum.
    r = 32
    density = _centre_density(r)[None, None]
    entropy = float(-(density * density.log()).sum())
    wall = torch.full((1, 3, r, r), 0.5)
    excess = {}
    for prior in ("none", "learned"):
        torch.manual_seed(0)
        net = FastHeatmap(resolution=r, width=8, prior=prior)
        opt = torch.optim.Adam(net.parameters(), lr=3e-2)
        for _ in range(150):
            loss = fixation_nll(net(wall), density)
            opt.zero_grad()
            loss.backward()
            opt.step()
        excess[prior] = loss.item() - entropy
    assert excess["none"] > 0.02
    assert excess["learned"] < 0.2 * excess["none"]
    assert FastHeatmap(prior="learned").init_kwargs["prior"] == "learned"
    assert FastHeatmap().prior is None
    for make in (FastHeatmap, lambda **kw: ResNetHeatmap(resolution=32, **kw)):
        with pytest.raises(
            ConfigError, match=r"gaze_model\.prior='centre': must be one of none, learned, gated"
        ):
            make(prior="centre")


def test_gated_prior_learns_a_mixing_weight_per_image():
    # Two frames with the same content map (a patch) whose densities mix it with the centre
    # bias in different proportions (0.9 / 0.1 and 0.1 / 0.9): a fixed weight can only
    # compromise; a weight gated by features that tell the frames apart fits both. Only the
    # prior is trained, on fixed heatmaps and features, so the test is of the gate alone.
    r = 32
    centre = _centre_density(r)
    patch = torch.zeros(r, r)
    patch[2:6, 2:6] = 1.0
    heat = torch.stack([patch, patch])[:, None]
    uniform = patch / patch.sum()
    density = torch.stack([0.9 * uniform + 0.1 * centre, 0.1 * uniform + 0.9 * centre])[:, None]
    entropy = float((-(density * density.log()).sum(dim=(1, 2, 3))).mean())
    features = torch.zeros(2, 4, 2, 2)
    features[1] = 1.0
    excess = {}
    for gate in (None, 4):
        torch.manual_seed(0)
        prior = LearnedPrior(gate)
        if gate is not None:  # zero-initialised: the gated prior starts as the fixed one
            torch.testing.assert_close(prior(heat, features), LearnedPrior()(heat))
        opt = torch.optim.Adam(prior.parameters(), lr=5e-2)
        for _ in range(300):
            loss = fixation_nll(prior(heat, features), density)
            opt.zero_grad()
            loss.backward()
            opt.step()
        excess[gate] = loss.item() - entropy
    assert excess[None] > 0.2
    assert excess[4] < 0.01
    with pytest.raises(ValueError, match="gated prior needs the features"):
        LearnedPrior(4)(heat)


def test_resnet_heatmap_out_resolution_and_weights_field():
    torch.manual_seed(0)
    net = ResNetHeatmap(resolution=64, out_resolution=16).eval()
    assert net(_rand(1, 3, 64, 64)).shape == (1, 1, 16, 16)
    with pytest.raises(ConfigError, match=r"gaze_model\.decoder='fpn': must be one of plain, unet"):
        ResNetHeatmap(resolution=64, decoder="fpn")
    with pytest.raises(ConfigError, match=r"model\.weights=/no/such/weights\.pt"):
        ResNetHeatmap(resolution=64, weights="/no/such/weights.pt")


def test_agil_log_probs_sum_to_one_over_pixels():
    torch.manual_seed(0)
    net = AGILGazeNet(in_frames=4).eval()
    log_probs = net((_rand(2, 4, 84, 84) * 255).to(torch.uint8))
    assert log_probs.shape == (2, 1, 84, 84)
    sums = log_probs.double().exp().sum(dim=(1, 2, 3))
    torch.testing.assert_close(sums, torch.ones(2, dtype=torch.float64), rtol=0, atol=1e-4)
    # other frame sizes come back at their own size
    assert net(_rand(1, 4, 96, 96)).shape == (1, 1, 96, 96)


def test_agil_gaze_net_averages_frame_flow_and_saliency_branches():
    torch.manual_seed(0)
    net = AGILGazeNet(flow_channels=2, saliency_channels=1).eval()
    frames, flow, saliency = _tgaze_inputs()
    log_probs = net(frames, flow, saliency)
    sums = log_probs.double().exp().sum(dim=(1, 2, 3))
    torch.testing.assert_close(sums, torch.ones(2, dtype=torch.float64), rtol=0, atol=1e-4)
    # the three branch maps, averaged, then one spatial softmax (TAGIL's gaze baseline)
    maps = [net.decoder(net.encoder(frames)), net.flow_branch(flow), net.saliency_branch(saliency)]
    expected = torch.log_softmax(torch.stack(maps).mean(dim=0).flatten(1), dim=1)
    torch.testing.assert_close(log_probs.flatten(1), expected)
    # each branch changes the prediction
    assert not torch.allclose(net(frames, flow.flip(0), saliency), log_probs)
    assert not torch.allclose(net(frames, flow, saliency.flip(0)), log_probs)
    with pytest.raises(ValueError, match="flow branch; pass `flow`"):
        net(frames)
    # with no flow or saliency branch it is AGIL's frames-only net (older checkpoints)
    assert AGILGazeNet().flow_branch is None and AGILGazeNet().saliency_branch is None


def test_tgaze_difficulty_head_reads_a_spatial_grid():
    torch.manual_seed(0)
    net = TGaze(difficulty_grid=7).eval()
    assert net.feature_dim == 64 * 7 * 7 and net.difficulty_head[0].in_features == 64 * 49
    _, _, features = net(*_tgaze_inputs())
    assert features.shape == (2, 64 * 49)
    # a 48 px input (a 2 x 2 map) pools to the same grid
    small = (_rand(1, 4, 48, 48), _rand(1, 2, 48, 48), _rand(1, 1, 48, 48))
    assert net(*small)[2].shape == (1, 64 * 49)
    assert TGaze().feature_dim == 64  # difficulty_grid 0: the global mean of older checkpoints


def test_tgaze_outputs():
    torch.manual_seed(0)
    net = TGaze().eval()
    log_probs, difficulty, features = net(*_tgaze_inputs())
    assert log_probs.shape == (2, 1, 84, 84)
    assert difficulty.shape == (2, 2)
    assert features.shape == (2, net.feature_dim)
    sums = log_probs.double().exp().sum(dim=(1, 2, 3))
    torch.testing.assert_close(sums, torch.ones(2, dtype=torch.float64), rtol=0, atol=1e-4)
    # the difficulty head reads exactly the returned features (SMOTE resamples these)
    torch.testing.assert_close(net.difficulty_from_features(features), difficulty)


def test_tgaze_branches_can_be_left_out_but_not_forgotten():
    torch.manual_seed(0)
    frames, flow, _ = _tgaze_inputs(1)
    no_saliency = TGaze(saliency_channels=0).eval()
    assert no_saliency(frames, flow)[0].shape == (1, 1, 84, 84)
    with pytest.raises(ValueError, match="flow"):
        no_saliency(frames)


def test_tgaze_param_groups_put_weight_decay_on_the_difficulty_head_only():
    net = TGaze()
    rest, head = net.param_groups(difficulty_weight_decay=1e-3)
    assert head["weight_decay"] == 1e-3 and rest["weight_decay"] == 0.0
    assert {id(p) for p in head["params"]} == {id(p) for p in net.difficulty_head.parameters()}
    assert len(rest["params"]) + len(head["params"]) == len(list(net.parameters()))
    torch.optim.AdamW(net.param_groups(1e-3), lr=1e-3)  # accepted by an optimiser


MODELS = [
    pytest.param(
        lambda: FastHeatmap(resolution=32, width=8), lambda: (_rand(2, 3, 32, 32),), id="fast"
    ),
    pytest.param(lambda: ResNetHeatmap(resolution=32), lambda: (_rand(1, 3, 32, 32),), id="resnet"),
    pytest.param(
        lambda: _with_random_prior(FastHeatmap(resolution=32, width=8, prior="learned")),
        lambda: (_rand(2, 3, 32, 32),),
        id="fast-prior",
    ),
    pytest.param(
        lambda: _with_random_prior(FastHeatmap(resolution=32, width=8, prior="gated")),
        lambda: (_rand(2, 3, 32, 32),),
        id="fast-gated",
    ),
    pytest.param(lambda: AGILGazeNet(dropout=0.2), lambda: (_rand(1, 4, 84, 84),), id="agil"),
    pytest.param(
        lambda: AGILGazeNet(flow_channels=2, saliency_channels=1),
        lambda: _tgaze_inputs(1),
        id="agil-3-branches",
    ),
    pytest.param(lambda: TGaze(difficulty_hidden=(16, 8)), lambda: _tgaze_inputs(1), id="tgaze"),
    pytest.param(
        lambda: TGaze(difficulty_hidden=(16, 8), difficulty_grid=3),
        lambda: _tgaze_inputs(1),
        id="tgaze-grid",
    ),
]


@pytest.mark.parametrize("make,inputs", MODELS)
def test_checkpoint_round_trip_rebuilds_an_identical_model(make, inputs, tmp_path):
    torch.manual_seed(0)
    model = make().eval()
    path = tmp_path / "gaze.pt"
    torch.save(to_checkpoint(model), path)
    torch.manual_seed(123)  # a different init, so equality comes from the stored weights
    rebuilt = from_checkpoint(path)
    assert type(rebuilt) is type(model) and not rebuilt.training
    assert rebuilt.init_kwargs == model.init_kwargs
    for (k, a), (k2, b) in zip(
        model.state_dict().items(), rebuilt.state_dict().items(), strict=True
    ):
        assert k == k2 and torch.equal(a, b)
    x = inputs()
    out_a, out_b = model(*x), rebuilt(*x)
    for a, b in zip(
        out_a if isinstance(out_a, tuple) else (out_a,),
        out_b if isinstance(out_b, tuple) else (out_b,),
        strict=True,
    ):
        assert torch.equal(a, b)


def test_checkpoint_errors_are_one_line(tmp_path):
    ckpt = to_checkpoint(AGILGazeNet())
    with pytest.raises(
        CheckpointError, match="holds a atari gaze model \\(agil\\), but a image one"
    ):
        from_checkpoint(ckpt, kind="image")
    ppo = tmp_path / "ppo.pt"
    torch.save({"policy": {}, "optimizer": {}}, ppo)
    with pytest.raises(CheckpointError, match="not a gaze-model checkpoint") as err:
        from_checkpoint(ppo)
    assert str(ppo) in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(CheckpointError, match="no such file"):
        from_checkpoint(tmp_path / "missing.pt")
    broken = dict(ckpt, state_dict={"encoder.0.weight": torch.zeros(1)})
    with pytest.raises(CheckpointError, match="cannot rebuild agil"):
        from_checkpoint(broken)


def test_fast_heatmap_learns_to_find_bright_patches():
    # Each image has one bright 6 x 6 patch on a dark background; the target marks it.
    rgb = 0.2 * _rand(4, 3, 32, 32)
    target = torch.zeros(4, 1, 32, 32)
    for i, (r, c) in enumerate([(4, 4), (20, 8), (8, 22), (22, 22)]):
        rgb[i, :, r : r + 6, c : c + 6] = 1.0
        target[i, :, r : r + 6, c : c + 6] = 1.0
    torch.manual_seed(0)
    net = FastHeatmap(resolution=32, width=8)
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(60):
        loss = torch.nn.functional.mse_loss(net(rgb), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0]
    with torch.no_grad():
        pred = net(rgb)
    assert pred[target > 0].mean() > 5 * pred[target == 0].mean()


def test_agil_learns_to_put_mass_on_the_gaze_target():
    torch.manual_seed(0)
    net = AGILGazeNet()
    frames = _rand(2, 4, 84, 84)
    target = torch.zeros(2, 1, 84, 84)
    target[..., 50:60, 20:30] = 1.0
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    first = None
    for _ in range(15):
        loss = kl_loss(net(frames), target)
        first = loss.item() if first is None else first
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert kl_loss(net(frames), target).item() < 0.7 * first
