"""Saliency metrics against values worked out by hand on tiny maps, plus their identities.

AUC-Borji and sAUC are checked three ways: against a literal, loop-by-loop transcription of
the MIT benchmark's `AUC_Borji.m` / `AUC_shuffled.m` drawing the same documented random
indices; against their expectation over the random draws, worked out without sampling (the
trapezoid area is linear in the false-positive rates); and, where pysaliency can be imported,
against its exact ROC code.
"""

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


# --- AUC-Borji and shuffled AUC ---------------------------------------------------------------


def _mit_split_auc(s_fix: np.ndarray, negatives: np.ndarray, step: float) -> float:
    """One split of MIT `AUC_Borji.m` / `AUC_shuffled.m`, loop by loop."""
    top = max(float(s_fix.max()), float(negatives.max()))
    n = int(math.floor(top / step + 1e-9))
    tp, fp = [0.0], [0.0]
    for k in range(n, -1, -1):  # allthreshes = fliplr(0:stepSize:max)
        thresh = k * step
        tp.append(sum(1 for v in s_fix if v >= thresh) / len(s_fix))
        fp.append(sum(1 for v in negatives if v >= thresh) / len(negatives))
    tp.append(1.0)
    fp.append(1.0)
    return sum((fp[i + 1] - fp[i]) * (tp[i + 1] + tp[i]) / 2 for i in range(len(tp) - 1))


def _mit_scaled(saliency: np.ndarray) -> np.ndarray:
    s = np.asarray(saliency, dtype=np.float64).ravel()
    return (s - s.min()) / (s.max() - s.min())


def mit_auc_borji(saliency, fixations, n_splits=100, step=0.1, seed=0) -> float:
    s = _mit_scaled(saliency)
    s_fix = s[np.asarray(fixations).ravel() > 0]
    # The draws M.auc_borji documents: rng.integers(0, H * W, size=(n_splits, N_fix)).
    r = np.random.default_rng(seed).integers(0, s.size, size=(n_splits, len(s_fix)))
    return float(np.mean([_mit_split_auc(s_fix, s[r[k]], step) for k in range(n_splits)]))


def mit_sauc(saliency, fixations, other, n_splits=100, step=0.1, seed=0) -> float:
    s = _mit_scaled(saliency)
    s_fix = s[np.asarray(fixations).ravel() > 0]
    ind = np.flatnonzero(np.asarray(other).ravel() > 0)
    n_oth = min(len(s_fix), len(ind))
    rng = np.random.default_rng(seed)  # as M.sauc documents: one permutation per split
    aucs = [
        _mit_split_auc(s_fix, s[ind[rng.permutation(len(ind))[:n_oth]]], step)
        for _ in range(n_splits)
    ]
    return float(np.mean(aucs))


def expected_split_auc(saliency, fixations, negative_pool, step=0.1) -> float:
    """E[AUC] over the random draws: each split's FPR at t has the expectation of the pool's
    share at or above t, and the trapezoid area is linear in the FPRs."""
    s = _mit_scaled(saliency)
    s_fix = s[np.asarray(fixations).ravel() > 0]
    pool = s[np.asarray(negative_pool).ravel() > 0]
    tp, fp = [0.0], [0.0]
    for k in range(int(math.floor(1.0 / step + 1e-9)), -1, -1):
        tp.append(float(np.mean(s_fix >= k * step)))
        fp.append(float(np.mean(pool >= k * step)))
    tp.append(1.0)
    fp.append(1.0)
    return float(np.trapezoid(tp, fp))


def _random_case(seed: int, shape=(12, 16), n_fix=9, smooth=True):
    rng = np.random.default_rng(seed)
    pred = rng.random(shape)
    if smooth:  # a smooth map with a peak, as a saliency model gives
        yy, xx = np.mgrid[: shape[0], : shape[1]]
        pred = pred * 0.3 + np.exp(-((yy - 4) ** 2 + (xx - 10) ** 2) / 18.0)
    fix = np.zeros(shape)
    fix.flat[rng.choice(fix.size, n_fix, replace=False)] = 1
    return pred, fix


def test_auc_borji_expectation_by_hand():
    # Scaled map [1, 0; .75, .25], fixated at 1 and .25; negatives uniform over all 4 pixels.
    # Thresholds 1.0 ... 0: TPR .5 down to t = .3, then 1. E[FPR]: 1/4 for t >= .8, 2/4 for
    # .7 ... .3, 3/4 for .2, .1, and 1 at t = 0. Area: .25 * .25 + .25 * .5 + .25 * .75 + .25
    # = 0.625.
    pred = np.array([[1.0, 0.0], [0.75, 0.25]])
    fix = np.array([[1, 0], [0, 1]])
    assert expected_split_auc(pred, fix, np.ones((2, 2))) == pytest.approx(0.625)
    approx(M.auc_borji(pred, fix, n_splits=20000), 0.625, 0.005)


def test_sauc_by_hand_takes_every_other_fixation_when_there_are_few():
    # The same map; other images fixated its pixels 0 and .75 (no more than N_fix = 2), so
    # every split takes both and the score is exact. FPR 0 for t >= .8, 1/2 for .7 ... .1,
    # 1 at 0: area .5 * .5 + .5 * 1 = 0.75.
    pred = np.array([[1.0, 0.0], [0.75, 0.25]])
    fix = np.array([[1, 0], [0, 1]])
    other = np.array([[0, 1], [1, 0]])
    approx(M.sauc(pred, fix, other), 0.75)
    approx(M.sauc(pred, fix, other, n_splits=1, seed=123), 0.75)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_auc_borji_matches_the_mit_loops(seed):
    pred, fix = _random_case(seed)
    for n_splits, step in ((100, 0.1), (7, 0.05), (3, 0.3)):
        expected = mit_auc_borji(pred, fix, n_splits, step, seed=seed + 10)
        approx(M.auc_borji(pred, fix, n_splits, step, seed=seed + 10), expected, 1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sauc_matches_the_mit_loops(seed):
    pred, fix = _random_case(seed)
    _, other_many = _random_case(seed + 100, n_fix=40)  # more other fixations than N_fix
    _, other_few = _random_case(seed + 200, n_fix=4)  # fewer: every split takes all
    for other in (other_many, other_few):
        for n_splits, step in ((100, 0.1), (5, 0.05)):
            expected = mit_sauc(pred, fix, other, n_splits, step, seed=seed)
            approx(M.sauc(pred, fix, other, n_splits, step, seed=seed), expected, 1e-12)


def test_sampled_aucs_converge_to_their_expectation():
    # Independent of how the draws are made: the mean over many splits is near E[AUC].
    pred, fix = _random_case(5, n_fix=15)
    approx(
        M.auc_borji(pred, fix, n_splits=4000),
        expected_split_auc(pred, fix, np.ones_like(fix)),
        0.01,
    )
    _, other = _random_case(6, n_fix=60)
    approx(M.sauc(pred, fix, other, n_splits=4000), expected_split_auc(pred, fix, other), 0.01)


def test_sauc_does_not_reward_a_centre_bias_that_auc_borji_rewards():
    # Every image is fixated near the centre; a centre-bias "model" separates fixations from
    # uniform pixels well, but not from the other images' (equally central) fixations. Few
    # fixations each, so that the union of ten other maps does not saturate the centre.
    rng = np.random.default_rng(0)
    h = w = 32
    yy, xx = np.mgrid[:h, :w]
    centre = np.exp(-((yy - 15.5) ** 2 + (xx - 15.5) ** 2) / (2 * 6.0**2))
    fix = np.zeros((12, h, w))
    for i in range(12):
        idx = rng.choice(h * w, 10, replace=False, p=(centre / centre.sum()).ravel())
        fix[i].flat[idx] = 1
    pred = np.broadcast_to(centre, fix.shape)
    borji = float(M.auc_borji(pred, fix).mean())
    shuffled = float(M.sauc(pred, fix, M.other_fixation_maps(fix)).mean())
    assert borji > 0.7
    assert abs(shuffled - 0.5) < 0.03


def test_sampled_aucs_are_seeded_per_map_and_chance_for_constant_maps():
    pred, fix = _random_case(3)
    one = M.auc_borji(pred, fix)
    batch = M.auc_borji(np.stack([np.ones_like(pred), pred]), np.stack([fix, fix]))
    assert float(batch[1]) == float(one)  # the same score wherever the map sits in a batch
    assert float(M.auc_borji(pred, fix, seed=1)) != float(one)
    approx(batch[0], 0.5)  # a constant map: one threshold, (0, 0) (1, 1)
    approx(M.sauc(np.full((4, 4), 3.0), np.eye(4), np.fliplr(np.eye(4))), 0.5)
    # Fixations move the score, not just the map: a perfect map beats its inverse.
    assert float(M.auc_borji(fix, fix)) > 0.9 > 0.5 > float(M.auc_borji(1 - fix, fix))


def test_sampled_aucs_undefined_without_fixations_or_others():
    pred, fix = _random_case(4)
    assert math.isnan(float(M.auc_borji(pred, np.zeros_like(fix))))
    assert math.isnan(float(M.sauc(pred, np.zeros_like(fix), fix)))
    assert math.isnan(float(M.sauc(pred, fix, np.zeros_like(fix))))
    with pytest.raises(ValueError, match="n_splits"):
        M.auc_borji(pred, fix, n_splits=0)


def test_other_fixation_maps_join_the_next_maps_of_the_batch_but_never_the_map_itself():
    fix = np.zeros((12, 4, 4))
    for i in range(12):
        fix[i].flat[i] = 1  # map i fixates pixel i
    other = M.other_fixation_maps(fix)
    for i in range(12):
        expected = {(i + k) % 12 for k in range(1, 11)}  # the next 10, cyclically
        assert set(np.flatnonzero(other[i].numpy())) == expected
    two = M.other_fixation_maps(fix[:2])
    assert set(np.flatnonzero(two[0].numpy())) == {1} and set(np.flatnonzero(two[1].numpy())) == {0}
    assert not M.other_fixation_maps(fix[:1]).any()  # one map has no others


def test_pysaliency_exact_roc_agrees_where_it_imports(monkeypatch):
    """pysaliency (a test-only reference; its import needs setuptools < 81) computes exact
    ROC areas over all thresholds. With few other fixations sAUC is exact too, and with a fine
    step and many splits AUC-Borji tends to its uniform-negatives area."""
    monkeypatch.setattr(np, "trapz", np.trapezoid, raising=False)  # gone in numpy 2.4
    roc = pytest.importorskip("pysaliency.roc", exc_type=ImportError)
    pred, fix = _random_case(7, n_fix=12)
    _, other = _random_case(8, n_fix=5)
    s = _mit_scaled(pred)
    positives = s[fix.ravel() > 0]
    ref_shuffled = roc.general_roc(positives, s[other.ravel() > 0])[0]
    approx(M.sauc(pred, fix, other, step=1e-4), ref_shuffled, 1e-9)
    ref_uniform = roc.general_roc(positives, s)[0]
    approx(M.auc_borji(pred, fix, n_splits=4000, step=1e-4), ref_uniform, 0.01)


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


def test_ssim_in_float32_equals_the_float64_computation():
    # ssim() filters in float32 for speed; on peaked gaze-like maps in [0, 1] it must agree
    # with pytorch_msssim run in float64 on the same maps.
    from pytorch_msssim import ssim as reference

    g = torch.Generator().manual_seed(1)
    p = torch.rand(6, 1, 84, 84, generator=g, dtype=torch.float64) ** 6
    t = torch.rand(6, 1, 84, 84, generator=g, dtype=torch.float64) ** 6
    want = reference(p, t, data_range=1.0, size_average=False, win_size=11, win_sigma=1.5)
    got = M.ssim(p[:, 0], t[:, 0])
    assert got.dtype == torch.float64
    assert torch.allclose(got, want, rtol=0.0, atol=1e-7)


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
    assert set(out) == {
        "mse",
        "ssim",
        "kl",
        "cc",
        "nss",
        "auc_judd",
        "auc_borji",
        "sauc",
        "sim",
        "iou@0.3",
    }
    assert out["auc_judd"] == pytest.approx(1.0)
    # Only the first map has fixations; its other map (the second) has none: sAUC undefined.
    assert out["auc_borji"] == pytest.approx(float(M.auc_borji(np.eye(3), np.eye(3))))
    assert math.isnan(out["sauc"])
    assert not math.isnan(out["nss"])
    assert out["cc"] == pytest.approx(1.0) and out["mse"] == 0.0 and out["iou@0.3"] == 1.0
