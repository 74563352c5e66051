"""Farnebäck flow, Itti-Koch saliency and fixation heatmaps on synthetic images."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gazebench.gaze.data.atari_head import atari_head_gaze_sigma_px
from gazebench.gaze.flow import farneback_flow, farneback_flow_sequence, flow_features
from gazebench.gaze.heatmap import fixation_heatmap, fixation_heatmaps, rescale_points
from gazebench.gaze.saliency import itti_koch_saliency, itti_koch_saliency_batch


def _texture(size: int = 84, seed: int = 0) -> np.ndarray:
    """Smooth random texture (blurred noise): trackable by Farnebäck everywhere."""
    noise = np.random.default_rng(seed).random((size + 16, size + 16)).astype(np.float32)
    smooth = cv2.GaussianBlur(noise, (0, 0), 2.0)
    smooth = (smooth - smooth.min()) / (smooth.max() - smooth.min())
    return (smooth * 255).astype(np.uint8)


@pytest.mark.parametrize("shift_xy", [(3, 0), (0, -2), (2, 2)])
def test_flow_recovers_a_shift(shift_xy: tuple[int, int]) -> None:
    big = _texture()
    dx, dy = shift_xy
    prev = big[8 : 8 + 84, 8 : 8 + 84]
    # Content moves by (+dx, +dy): the next frame at (x, y) shows prev at (x - dx, y - dy).
    nxt = big[8 - dy : 8 - dy + 84, 8 - dx : 8 - dx + 84]
    flow = farneback_flow(prev, nxt)
    assert flow.shape == (84, 84, 2) and flow.dtype == np.float32
    inner = flow[16:-16, 16:-16].reshape(-1, 2)
    med = np.median(inner, axis=0)
    assert med == pytest.approx([dx, dy], abs=0.35)


def test_flow_sequence_is_zero_at_segment_starts_and_modes() -> None:
    big = _texture(seed=1)
    frames = np.stack([big[8:92, 8 - k : 92 - k] for k in range(4)])  # moves right 1 px/frame
    starts = np.array([True, False, True, False])
    flow = farneback_flow_sequence(frames, starts, threads=2)
    assert flow.shape == (4, 84, 84, 2)
    assert not flow[0].any() and not flow[2].any()
    assert np.median(flow[1, 16:-16, 16:-16, 0]) == pytest.approx(1.0, abs=0.3)
    assert np.allclose(flow[3], farneback_flow(frames[2], frames[3]))

    dxdy = flow_features(flow, "dxdy")
    mag = flow_features(flow, "magnitude")
    assert dxdy.shape == (4, 2, 84, 84) and mag.shape == (4, 1, 84, 84)
    assert np.allclose(mag[:, 0], np.hypot(flow[..., 0], flow[..., 1]), atol=1e-5)
    with pytest.raises(ValueError, match="flow_mode"):
        flow_features(flow, "rgb")


def _disk_grid(odd: tuple[int, int], odd_rgb, other_rgb, noise: float, seed: int) -> np.ndarray:
    img = np.full((84, 84, 3), 40, np.uint8)
    for cx in range(10, 84, 16):
        for cy in range(10, 84, 16):
            colour = odd_rgb if (cx, cy) == odd else other_rgb
            cv2.circle(img, (cx, cy), 4, colour, -1)
    noisy = img + np.random.default_rng(seed).normal(0, noise, img.shape)
    return np.clip(noisy, 0, 255).astype(np.uint8)


def _peak_xy(saliency: np.ndarray) -> tuple[int, int]:
    y, x = np.unravel_index(int(saliency.argmax()), saliency.shape)
    return int(x), int(y)


@pytest.mark.parametrize(
    "odd, odd_rgb, other_rgb",
    [
        ((42, 42), (255, 30, 30), (30, 255, 30)),  # one red among green
        ((26, 58), (255, 30, 30), (30, 255, 30)),
        ((58, 26), (30, 255, 30), (255, 30, 30)),  # one green among red
    ],
)
def test_colour_singleton_is_the_saliency_peak(odd, odd_rgb, other_rgb) -> None:
    # Red and green of equal intensity: only the colour channel can single the odd disk out.
    img = _disk_grid(odd, odd_rgb, other_rgb, noise=3.0, seed=odd[0])
    sal = itti_koch_saliency(img)
    assert sal.shape == (84, 84) and sal.dtype == np.float32
    assert 0.0 <= sal.min() and sal.max() == pytest.approx(1.0)
    px, py = _peak_xy(sal)
    assert np.hypot(px - odd[0], py - odd[1]) <= 6


def test_bright_blob_on_plain_background_is_the_peak_in_grayscale() -> None:
    rng = np.random.default_rng(3)
    for _ in range(3):
        x, y = (int(v) for v in rng.integers(12, 72, 2))
        img = np.full((84, 84), 60, np.uint8)
        cv2.circle(img, (x, y), 4, 230, -1)
        sal = itti_koch_saliency(img)
        px, py = _peak_xy(sal)
        assert np.hypot(px - x, py - y) <= 5


def test_orientation_singleton_is_the_peak() -> None:
    img = np.zeros((84, 84), np.uint8)
    odd = (42, 42)
    for cx in range(10, 84, 16):
        for cy in range(10, 84, 16):
            if (cx, cy) == odd:
                cv2.line(img, (cx - 5, cy), (cx + 5, cy), 255, 2)
            else:
                cv2.line(img, (cx, cy - 5), (cx, cy + 5), 255, 2)
    px, py = _peak_xy(itti_koch_saliency(img))
    assert np.hypot(px - odd[0], py - odd[1]) <= 6


def test_flat_image_has_no_salient_region_and_batch_matches_single() -> None:
    flat = np.full((84, 84, 3), 128, np.uint8)
    assert not itti_koch_saliency(flat).any()
    imgs = np.stack([_disk_grid((42, 42), (255, 30, 30), (30, 255, 30), 3.0, s) for s in range(3)])
    batch = itti_koch_saliency_batch(imgs)
    assert np.allclose(batch[1], itti_koch_saliency(imgs[1]), atol=1e-5)
    with pytest.raises(ValueError, match="images"):
        itti_koch_saliency(np.zeros((84, 84, 4), np.uint8))


def test_heatmap_peak_normalisation_and_dropped_points() -> None:
    pts = np.array([[20.5, 30.5], [20.5, 30.5], [200.0, 5.0], [-1.0, 3.0]])  # 2 outside
    hm = fixation_heatmap(pts, 84, 84, sigma_px=3.0)
    assert hm.shape == (84, 84) and hm.dtype == np.float32
    assert hm.sum() == pytest.approx(1.0, abs=1e-5)
    assert np.unravel_index(int(hm.argmax()), hm.shape) == (30, 20)  # (row, col) = (y, x)
    hm_max = fixation_heatmap(pts, 84, 84, sigma_px=3.0, normalize="max")
    assert hm_max.max() == pytest.approx(1.0)
    assert np.allclose(hm_max / hm_max.sum(), hm, atol=1e-6)
    # Only off-map points: an empty (all-zero) map, not NaNs.
    assert not fixation_heatmap(np.array([[-5.0, -5.0]]), 84, 84, 3.0).any()
    # Anisotropic blur: wider along x than y.
    aniso = fixation_heatmap(np.array([[42.0, 42.0]]), 84, 84, sigma_px=(1.0, 4.0))
    assert aniso[42, 46] > aniso[46, 42]


def test_batched_heatmaps_match_single_maps() -> None:
    pts = np.array([[10.0, 10.0], [50.0, 60.0], [51.0, 61.0], [70.0, 5.0]], np.float32)
    offsets = np.array([0, 1, 1, 3, 4])  # second map has no point
    maps = fixation_heatmaps(pts, offsets, 84, 84, (2.85, 2.93))
    assert maps.shape == (4, 84, 84)
    assert not maps[1].any()
    for i in (0, 2, 3):
        single = fixation_heatmap(pts[offsets[i] : offsets[i + 1]], 84, 84, (2.85, 2.93))
        assert np.allclose(maps[i], single, atol=1e-7)


def test_rescale_points_and_atari_head_sigma() -> None:
    pts = rescale_points(
        np.array([[80.0, 105.0], [0.0, 0.0], [160.0, 210.0]]), (160, 210), (84, 84)
    )
    assert np.allclose(pts, [[42.0, 42.0], [0.0, 0.0], [84.0, 84.0]])
    sy, sx = atari_head_gaze_sigma_px(84, 84)
    assert sy == pytest.approx(2.85) and sx == pytest.approx(2.926, abs=1e-3)
