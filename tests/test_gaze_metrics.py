"""Saliency metrics against values worked out by hand on tiny maps, plus their identities."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from gazebench.gaze import metrics as M


def approx(value: torch.Tensor, expected: float, tol: float = 1e-9) -> None:
    assert float(value) == pytest.approx(expected, abs=tol)


# --- KL(target || pred), MIT KLdiv.m ---------------------------------------------------------


def test_kl_uniform_prediction_of_two_fixated_pixels():
    # P = 1/4 everywhere; Q = 1/2 on the diagonal. KL = 2 * 0.5 * log(0.5 / 0.25) = log 2.
    approx(M.kl_divergence(np.ones((2, 2)), np.eye(2)), math.log(2), 1e-8)


def test_kl_partial_overlap():
    # P = [3, 1, 0, 0] / 4, Q = [1, 1, 0, 0] / 2:
    # KL = 0.5 log(0.5 / 0.75) + 0.5 log(0.5 / 0.25) = 0.5 log(4 / 3).
    approx(
        M.kl_divergence([[3.0, 1.0], [0.0, 0.0]], [[1.0, 1.0], [0.0, 0.0]]),
        0.5 * math.log(4 / 3),
        1e-8,
    )


def test_kl_eps_inside_the_log_bounds_a_missed_fixation():
    # P = [1, 0], Q = [0, 1]: KL = 1 * log(eps + 1 / (0 + eps)) = log(1e10) with eps = 1e-10.
    approx(M.kl_divergence(np.array([[1.0, 0.0]]), np.array([[0.0, 1.0]])), 10 * math.log(10), 1e-6)


def test_kl_of_a_map_with_itself_is_zero():
    x = torch.rand(3, 8, 8) + 0.01
    assert torch.allclose(M.kl_divergence(x, x), torch.zeros(3, dtype=torch.float64), atol=1e-6)


def test_kl_is_asymmetric_target_first():
    p, q = np.array([[0.9, 0.1]]), np.array([[0.5, 0.5]])
    # KL(q || p) = 0.5 log(0.5/0.9) + 0.5 log(0.5/0.1)
    approx(M.kl_divergence(p, q), 0.5 * math.log(0.5 / 0.9) + 0.5 * math.log(5), 1e-8)


# --- CC -------------------------------------------------------------------------------------


def test_cc_by_hand():
    # deviations from 2.5: p = [-1.5, -0.5, 0.5, 1.5], q = [-1.5, 0.5, -0.5, 1.5]
    # sum pq = 2.25 - 0.25 - 0.25 + 2.25 = 4; sum p^2 = sum q^2 = 5; r = 4 / 5.
    approx(M.cc([[1.0, 2.0], [3.0, 4.0]], [[1.0, 3.0], [2.0, 4.0]]), 0.8)


def test_cc_identities():
    x = np.array([[1.0, 2.0], [3.0, 4.0]])
    approx(M.cc(x, x), 1.0)
    approx(M.cc(x, 2 * x + 7), 1.0)
    approx(M.cc(x, -x), -1.0)
    approx(M.cc(x, np.ones((2, 2))), 0.0)  # a constant map: no correlation to measure


# --- NSS ------------------------------------------------------------------------------------


def test_nss_by_hand_uses_matlab_std():
    # P = [0, 0, 0, 4]: mean 1, deviations [-1, -1, -1, 3], sum of squares 12,
    # std (N - 1) = sqrt(12 / 3) = 2. At the fixated pixel: (4 - 1) / 2 = 1.5.
    pred = np.array([[0.0, 0.0], [0.0, 4.0]])
    approx(M.nss(pred, [[0, 0], [0, 1]]), 1.5)
    # Two fixations, one at a 0 (-0.5) and one at the 4 (1.5): mean 0.5.
    approx(M.nss(pred, [[1, 0], [0, 1]]), 0.5)


def test_nss_undefined_without_fixations_and_zero_for_constant_prediction():
    assert math.isnan(float(M.nss(np.random.rand(3, 3), np.zeros((3, 3)))))
    approx(M.nss(np.ones((3, 3)), np.eye(3)), 0.0)


# --- AUC-Judd -------------------------------------------------------------------------------


def test_auc_judd_by_hand():
    # Fixated values 0.9, 0.3; others 0.1, 0.5.
    # t = 0.9: TPR 1/2, FPR 0/2; t = 0.3: TPR 1, FPR 1/2 (0.5 >= 0.3).
    # Curve (0,0) (0,.5) (.5,1) (1,1): area 0 + 0.5*(0.5+1)/2 + 0.5*(1+1)/2 = 0.875.
    approx(M.auc_judd([[0.9, 0.1], [0.5, 0.3]], [[1, 0], [0, 1]]), 0.875)


def test_auc_judd_perfect_and_constant_predictors():
    fix = np.zeros((3, 3))
    fix[0, 0] = fix[2, 1] = 1
    approx(M.auc_judd(fix, fix), 1.0)  # ties among the fixated pixels must not cost anything
    approx(M.auc_judd(np.full((3, 3), 0.2), fix), 0.5)  # chance
    assert math.isnan(float(M.auc_judd(fix, np.zeros((3, 3)))))


# --- SIM ------------------------------------------------------------------------------------


def test_sim_by_hand():
    # P = [.5, 0, 0, .5], Q = [.5, .5, 0, 0]: sum of minima = 0.5.
    approx(M.sim(np.eye(2), [[1.0, 1.0], [0.0, 0.0]]), 0.5)


def test_sim_min_max_scales_before_normalising_as_mit_does():
    # [2,3,3,4] -> [0,.5,.5,1] and [0,1,1,2] -> [0,.5,.5,1]: identical after SIM.m's scaling.
    approx(M.sim([[2.0, 3.0], [3.0, 4.0]], [[0.0, 1.0], [1.0, 2.0]]), 1.0)


def test_sim_of_a_map_with_itself_is_one():
    x = torch.rand(2, 1, 5, 5)
    assert torch.allclose(M.sim(x, x), torch.ones(2, dtype=torch.float64))


# --- IoU@0.3 --------------------------------------------------------------------------------


def test_iou_by_hand():
    # pred >= 0.3 at {a, b}; target >= 0.3 at {b, c}: |A n B| / |A u B| = 1 / 3.
    approx(M.iou_at([[1.0, 0.5], [0.2, 0.0]], [[0.2, 1.0], [0.9, 0.0]]), 1 / 3)


def test_iou_min_max_scales_each_map():
    # pred min-max -> [0, .2, .6, 1]: >= 0.3 at {c, d}; target {d}: IoU 1/2.
    approx(M.iou_at([[0.5, 0.6], [0.8, 1.0]], [[0.0, 0.0], [0.0, 1.0]]), 0.5)
    approx(M.iou_at([[0.5, 0.6], [0.8, 1.0]], [[0.0, 0.0], [0.0, 1.0]], threshold=0.7), 1.0)


def test_iou_disjoint_is_zero_and_identical_is_one():
    a = np.zeros((4, 4))
    b = np.zeros((4, 4))
    a[0, 0], b[3, 3] = 1.0, 1.0
    approx(M.iou_at(a, b), 0.0)
    approx(M.iou_at(a, a), 1.0)
    approx(M.iou_at(np.zeros((4, 4)), np.zeros((4, 4))), 0.0)


# --- SSIM and MSE ---------------------------------------------------------------------------


def test_ssim_of_constant_maps_by_hand():
    # Constant maps have no variance, so SSIM = (2 a b + C1) / (a^2 + b^2 + C1) * (C2 / C2),
    # C1 = (0.01 * data_range)^2 = 1e-4. a = 0.02, b = 0.01 (dim maps, where C1 matters):
    # (4e-4 + 1e-4) / (4e-4 + 1e-4 + 1e-4) = 5 / 6.
    approx(M.ssim(np.full((5, 5), 0.02), np.full((5, 5), 0.01)), 5 / 6, 1e-5)


def test_ssim_of_a_map_with_itself_is_one_and_drops_for_noise():
    x = torch.rand(2, 16, 16, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(M.ssim(x, x), torch.ones(2, dtype=torch.float64), atol=1e-6)
    assert float(M.ssim(x[0], x[1])) < 0.5


def test_mse_by_hand():
    approx(M.mse(np.eye(2), np.zeros((2, 2))), 0.5)  # (1 + 0 + 0 + 1) / 4


# --- batching and the summary ---------------------------------------------------------------


def test_batched_inputs_give_one_score_per_map():
    pred = torch.stack([torch.eye(3), torch.ones(3, 3)]).unsqueeze(1)  # (2, 1, 3, 3)
    target = torch.eye(3).expand(2, 1, 3, 3)
    scores = M.cc(pred, target)
    assert scores.shape == (2,)
    assert float(scores[0]) == pytest.approx(1.0) and float(scores[1]) == 0.0


def test_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match="differ in shape"):
        M.mse(np.zeros((2, 2)), np.zeros((3, 3)))


def test_all_metrics_averages_and_skips_maps_without_fixations():
    pred = np.stack([np.eye(3), np.eye(3)])
    fixations = np.stack([np.eye(3), np.zeros((3, 3))])  # second map has none
    out = M.all_metrics(pred, pred, fixations)
    assert set(out) == {"mse", "ssim", "kl", "cc", "nss", "auc_judd", "sim", "iou@0.3"}
    assert out["auc_judd"] == pytest.approx(1.0)
    assert not math.isnan(out["nss"])
    assert out["cc"] == pytest.approx(1.0) and out["mse"] == 0.0 and out["iou@0.3"] == 1.0
