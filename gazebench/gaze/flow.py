"""Farnebäck dense optical flow between consecutive frames (the T-Gaze motion branch).

The network gets the flow itself, as (dx, dy) channels or as its magnitude, never a colour
rendering of it.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np

# pyr_scale, levels, winsize, iterations, poly_n, poly_sigma, flags: the values OpenCV's
# documentation and tutorial use for Farnebäck (2003) flow, and the ones this project fixes.
FARNEBACK_PARAMS = (0.5, 3, 15, 3, 5, 1.2, 0)
FLOW_MODES = ("dxdy", "magnitude")


def farneback_flow(prev: np.ndarray, next: np.ndarray) -> np.ndarray:
    """Flow from `prev` to `next`, both (H, W) uint8 grayscale -> (H, W, 2) float32 (dx, dy) px."""
    if prev.shape != next.shape or prev.ndim != 2:
        raise ValueError(
            f"farneback_flow needs two (H, W) frames of one size, got {prev.shape} and {next.shape}"
        )
    return cv2.calcOpticalFlowFarneback(
        np.ascontiguousarray(prev, dtype=np.uint8),
        np.ascontiguousarray(next, dtype=np.uint8),
        None,
        *FARNEBACK_PARAMS,
    )


def farneback_flow_sequence(
    frames: np.ndarray,
    segment_starts: np.ndarray | None = None,
    threads: int = 1,
) -> np.ndarray:
    """Flow into each frame of an (N, H, W) uint8 sequence -> (N, H, W, 2) float32.

    flow[t] is the flow from frames[t-1] to frames[t]. It is zero at t=0 and wherever
    `segment_starts[t]` is true (a new trial or episode), so no flow crosses a cut.
    `threads` > 1 splits the pairs over a thread pool; OpenCV releases the GIL while it works.
    """
    frames = np.asarray(frames)
    if frames.ndim != 3:
        raise ValueError(f"expected (N, H, W) frames, got shape {frames.shape}")
    n = len(frames)
    out = np.zeros((*frames.shape, 2), dtype=np.float32)
    starts = np.zeros(n, dtype=bool) if segment_starts is None else np.asarray(segment_starts)
    pairs = [t for t in range(1, n) if not starts[t]]

    def work(chunk: list[int]) -> None:
        for t in chunk:
            out[t] = farneback_flow(frames[t - 1], frames[t])

    if threads <= 1 or len(pairs) < 2 * threads:
        work(pairs)
    else:
        chunks = [pairs[i::threads] for i in range(threads)]
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(work, chunks))
    return out


def flow_features(flow: np.ndarray, mode: str = "dxdy") -> np.ndarray:
    """(..., H, W, 2) flow -> channels-first network input: (..., 2, H, W) for "dxdy",
    (..., 1, H, W) for "magnitude" (Euclidean length of the flow vector)."""
    if mode == "dxdy":
        return np.moveaxis(flow, -1, -3).astype(np.float32, copy=False)
    if mode == "magnitude":
        return np.sqrt((flow.astype(np.float32) ** 2).sum(axis=-1))[..., None, :, :]
    raise ValueError(f"flow_mode must be one of {', '.join(FLOW_MODES)}, got {mode!r}")
