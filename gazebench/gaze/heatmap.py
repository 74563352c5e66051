"""Fixation heatmaps: the one place where gaze points become blurred, normalised maps.

Used by the Atari-HEAD cache and by the image-gaze datasets. A map is made the usual way
(e.g. Bylinskii et al. 2019, "What do different evaluation metrics tell us about saliency
models?"): a zero map, +1 at each fixation's pixel, a Gaussian blur, then a normalisation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

# OpenCV's Python bindings wrap arrays of at most 128 channels.
_MAX_BLUR_CHANNELS = 128


def rescale_points(
    points_xy: np.ndarray,
    src_size_wh: tuple[float, float],
    dst_size_wh: tuple[float, float],
) -> np.ndarray:
    """Rescale (N, 2) x,y points from a source frame to a target map (both origin top-left).

    A point at the source's left edge (x=0) maps to 0 and one at the right edge (x=W_src)
    maps to W_dst, i.e. continuous pixel coordinates, so `floor` gives the target pixel.
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    scale = np.array(
        [dst_size_wh[0] / src_size_wh[0], dst_size_wh[1] / src_size_wh[1]], dtype=np.float64
    )
    return (pts * scale).astype(np.float32)


def _sigma_yx(sigma_px: float | Sequence[float]) -> tuple[float, float]:
    if isinstance(sigma_px, (int, float)):
        sy = sx = float(sigma_px)
    else:
        sy, sx = (float(s) for s in sigma_px)
    if sy < 0 or sx < 0:
        raise ValueError(f"sigma_px must be >= 0, got {sigma_px}")
    return sy, sx


def _blur(maps_hwc: np.ndarray, sigma_yx: tuple[float, float]) -> np.ndarray:
    sy, sx = sigma_yx
    if sy == 0 and sx == 0:
        return maps_hwc
    # Kernel truncated at 4 sigma with reflected borders, as in the Atari-HEAD gaze code
    # (preprocess_gaze_heatmap: kernel half-size int(4*sigma), REFLECT padding).
    kx = 2 * max(1, math.ceil(4 * sx)) + 1 if sx > 0 else 1
    ky = 2 * max(1, math.ceil(4 * sy)) + 1 if sy > 0 else 1
    out = np.empty_like(maps_hwc)
    for start in range(0, maps_hwc.shape[2], _MAX_BLUR_CHANNELS):
        chunk = np.ascontiguousarray(maps_hwc[:, :, start : start + _MAX_BLUR_CHANNELS])
        blurred = cv2.GaussianBlur(
            chunk, (kx, ky), sigmaX=sx, sigmaY=sy, borderType=cv2.BORDER_REFLECT_101
        )
        out[:, :, start : start + _MAX_BLUR_CHANNELS] = blurred.reshape(chunk.shape)
    return out


def _normalise(maps: np.ndarray, normalize: str) -> np.ndarray:
    """Normalise (N, H, W) maps in place; an all-zero map (no fixations) stays zero."""
    if normalize == "sum":
        denom = maps.sum(axis=(1, 2), keepdims=True)
    elif normalize == "max":
        denom = maps.max(axis=(1, 2), keepdims=True)
    elif normalize == "none":
        return maps
    else:
        raise ValueError(f"normalize must be 'sum', 'max' or 'none', got {normalize!r}")
    np.divide(maps, denom, out=maps, where=denom > 0)
    return maps


def fixation_heatmaps(
    points_xy: np.ndarray,
    offsets: np.ndarray,
    height: int,
    width: int,
    sigma_px: float | Sequence[float],
    normalize: str = "sum",
) -> np.ndarray:
    """Batched `fixation_heatmap`: map i is made from points_xy[offsets[i]:offsets[i+1]].

    Points are x,y in the target map's continuous pixel coordinates; points outside the map
    are dropped. Returns (N, height, width) float32. Marking is one `np.add.at` over all maps
    and the blur one multi-channel GaussianBlur per 128 maps, so it stays vectorised.
    """
    offsets = np.asarray(offsets, dtype=np.int64)
    n_maps = len(offsets) - 1
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if n_maps < 0 or offsets[0] != 0 or offsets[-1] != len(pts) or np.any(np.diff(offsets) < 0):
        raise ValueError("offsets must start at 0, be non-decreasing and end at len(points_xy)")
    map_of_point = np.repeat(np.arange(n_maps), np.diff(offsets))
    col = np.floor(pts[:, 0]).astype(np.int64)
    row = np.floor(pts[:, 1]).astype(np.int64)
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    maps = np.zeros((height, width, max(n_maps, 1)), dtype=np.float32)
    np.add.at(maps, (row[inside], col[inside], map_of_point[inside]), 1.0)
    maps = _blur(maps, _sigma_yx(sigma_px))[:, :, :n_maps]
    maps = np.ascontiguousarray(maps.transpose(2, 0, 1))
    return _normalise(maps, normalize)


def fixation_heatmap(
    points_xy: np.ndarray,
    height: int,
    width: int,
    sigma_px: float | Sequence[float],
    normalize: str = "sum",
) -> np.ndarray:
    """(N, 2) x,y fixations in the map's pixel coordinates -> (height, width) float32 map.

    `sigma_px` is one sigma or (sigma_y, sigma_x). `normalize="sum"` makes a probability map
    (sum 1, what KL-trained gaze nets expect), `"max"` scales the peak to 1. A map without
    fixations on it is all zeros.
    """
    pts = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    return fixation_heatmaps(pts, np.array([0, len(pts)]), height, width, sigma_px, normalize)[0]


def blur_density(
    density: np.ndarray, sigma_px: float | Sequence[float], normalize: str = "max"
) -> np.ndarray:
    """An (H, W) density of fixations -> the (H, W) float32 map its fixations give on average:
    the density blurred and normalised as `fixation_heatmap` blurs and normalises marked
    fixations (the expected fixation map, up to its normalisation)."""
    d = np.asarray(density, dtype=np.float32)
    if d.ndim != 2:
        raise ValueError(f"density must be (H, W), got {d.shape}")
    blurred = _blur(np.ascontiguousarray(d[:, :, None]), _sigma_yx(sigma_px))
    return _normalise(blurred.reshape(1, *d.shape).copy(), normalize)[0]
