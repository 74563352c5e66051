"""Gaze and behavioural-cloning losses against values worked out by hand."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from gazebench.gaze.losses import (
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
