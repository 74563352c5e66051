"""Gaze and behavioural-cloning losses against values worked out by hand."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from gazebench.gaze.losses import (
    fixation_nll,
    focal_loss,
    hard_state_weights,
    kl_loss,
    mse_heatmap_loss,
    weighted_cross_entropy,
)

LN2 = math.log(2)
TARGET = torch.eye(2).view(1, 1, 2, 2)  # Q = 1/2 on the diagonal


@pytest.mark.parametrize(
    "pred,pred_is",
    [
        (torch.full((1, 1, 2, 2), math.log(0.25)), "log_probs"),
        (torch.zeros(1, 1, 2, 2), "logits"),
        (torch.full((1, 1, 2, 2), 2.0), "probs"),
    ],
)
def test_kl_loss_of_a_uniform_prediction(pred, pred_is):
    # P = 1/4 everywhere: KL = 2 * 0.5 * log(0.5 / 0.25) = log 2.
    assert float(kl_loss(pred, TARGET, pred_is=pred_is)) == pytest.approx(LN2, abs=1e-6)


def test_kl_loss_is_zero_at_the_target_and_has_gradients():
    logits = torch.log(TARGET.clamp(min=1e-12))
    loss = kl_loss(logits, TARGET, pred_is="logits")
    assert loss.item() == pytest.approx(0.0, abs=1e-6)
    wrong = torch.zeros(1, 1, 2, 2, requires_grad=True)
    kl_loss(wrong, TARGET, pred_is="logits").backward()
    assert wrong.grad.abs().sum() > 0


def test_kl_loss_rejects_an_unknown_kind():
    with pytest.raises(ValueError, match="pred_is"):
        kl_loss(torch.zeros(1, 1, 2, 2), TARGET, pred_is="softmax")


def test_fixation_nll_by_hand():
    # A uniform map over 4 pixels: every fixation costs log 4 nats.
    fix = torch.zeros(2, 1, 2, 2)
    fix[0, 0, 0, 0] = fix[1, 0, 1, 1] = fix[1, 0, 0, 1] = 1.0
    uniform = torch.full((2, 1, 2, 2), 0.3)
    assert float(fixation_nll(uniform, fix)) == pytest.approx(math.log(4), abs=1e-6)
    # Map 0 puts 1/2 on its fixation; map 1 puts 1/8 and 1/4 on its two (mean per fixation),
    # then the batch mean over maps.
    pred = torch.tensor([[[[4.0, 2.0], [1.0, 1.0]]], [[[3.0, 2.0], [2.0, 1.0]]]])
    want = (-math.log(0.5) + (-math.log(1 / 8) - math.log(2 / 8)) / 2) / 2
    assert float(fixation_nll(pred, fix)) == pytest.approx(want, abs=1e-6)
    # Counts weigh fixations: two fixations on one pixel count twice.
    counts = fix.clone()
    counts[1, 0, 1, 1] = 2.0
    want1 = (-2 * math.log(1 / 8) - math.log(2 / 8)) / 3
    assert float(fixation_nll(pred, counts)) == pytest.approx((-math.log(0.5) + want1) / 2)


def test_fixation_nll_skips_maps_without_fixations_and_has_gradients():
    fix = torch.zeros(2, 1, 2, 2)
    fix[0, 0, 0, 0] = 1.0
    logits = torch.zeros(2, 1, 2, 2, requires_grad=True)
    loss = fixation_nll(logits, fix, pred_is="logits")
    assert float(loss) == pytest.approx(math.log(4), abs=1e-6)  # map 1 adds nothing
    loss.backward()
    assert logits.grad[0].abs().sum() > 0 and logits.grad[1].abs().sum() == 0
    empty = torch.zeros(1, 1, 2, 2, requires_grad=True)
    nothing = fixation_nll(empty, torch.zeros(1, 1, 2, 2), pred_is="logits")
    assert float(nothing) == 0.0
    nothing.backward()  # a batch without fixations is a zero with a graph, not NaN


def test_fixation_nll_is_least_at_the_density_its_fixations_come_from():
    # Fixations drawn from a sharp density: the density itself scores a lower NLL than its
    # blurred form, which is what a KL loss on blurred maps converges to.
    gen = torch.Generator().manual_seed(0)
    density = torch.zeros(16, 16)
    density[4:6, 4:6], density[10:12, 9:13] = 6.0, 1.0
    density = (density + 0.01) / (density + 0.01).sum()
    idx = torch.multinomial(density.flatten(), 4000, replacement=True, generator=gen)
    fix = torch.bincount(idx, minlength=256).float().view(1, 1, 16, 16)
    blurred = F.avg_pool2d(density.view(1, 1, 16, 16), 5, stride=1, padding=2)
    sharp = fixation_nll(density.view(1, 1, 16, 16), fix)
    assert float(sharp) < float(fixation_nll(blurred, fix)) - 0.1
    assert float(sharp) < float(fixation_nll(torch.ones(1, 1, 16, 16), fix))


def test_mse_heatmap_loss_by_hand():
    assert float(mse_heatmap_loss(TARGET, torch.zeros_like(TARGET))) == pytest.approx(0.5)


def test_focal_loss_by_hand():
    logits = torch.zeros(2, 2)  # p_t = 1/2 for both samples
    # hard (label 1): 0.25 * (1/2)^2 * ln 2; easy (label 0): 0.75 * (1/2)^2 * ln 2.
    hard = 0.25 * 0.25 * LN2
    easy = 0.75 * 0.25 * LN2
    assert float(focal_loss(logits, torch.tensor([1, 0]))) == pytest.approx((hard + easy) / 2)
    # p_t = 3/4: 0.25 * (1/4)^2 * ln(4/3)
    confident = torch.tensor([[0.0, math.log(3)]])
    expected = 0.25 * 0.0625 * math.log(4 / 3)
    assert float(focal_loss(confident, torch.tensor([1]))) == pytest.approx(expected)


def test_focal_loss_reduces_to_cross_entropy():
    logits = torch.randn(5, 2, generator=torch.Generator().manual_seed(0))
    labels = torch.tensor([0, 1, 1, 0, 1])
    ce = F.cross_entropy(logits, labels)
    assert float(focal_loss(logits, labels, alpha=None, gamma=0.0)) == pytest.approx(float(ce))
    assert float(focal_loss(logits, labels, alpha=None)) < float(ce)  # easy examples down-weighted


def test_weighted_cross_entropy_by_hand():
    logits = torch.zeros(2, 2)  # CE = ln 2 for each sample
    weights = hard_state_weights(torch.tensor([True, False]), alpha=2.0)
    assert weights.tolist() == [2.0, 1.0]
    loss = weighted_cross_entropy(logits, torch.tensor([0, 1]), weights)
    assert float(loss) == pytest.approx((2 * LN2 + LN2) / 2)
