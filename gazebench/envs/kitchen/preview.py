"""Top-down maps and layout previews for KitchenSearch (cv2 drawing, no extra assets).

Map convention: north (+y) is up, ``px_per_m`` pixels per metre, a fixed margin around
the room's bounding rectangle. ``draw_trajectory`` recovers the scale from the image
width, so it works on any map made by ``top_down_map`` for the same env.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .geometry import bounding_half_extents, points_in_polygon, quat_yaw, rect_corners
from .grid import cell_centres
from .layout import seed_range

MARGIN_M = 0.3
# RGB colours by part kind (drawn in order of each part's top height).
_KIND_RGB = {
    "wall": (60, 60, 70),
    "counter": (150, 130, 110),
    "cabinet": (175, 160, 140),
    "stove": (90, 90, 95),
    "sink": (120, 140, 160),
    "fridge": (200, 205, 215),
    "island": (150, 130, 110),
    "table": (170, 120, 70),
    "chair": (140, 95, 60),
    "occluder": (110, 90, 140),
    "obstacle": (190, 150, 80),
    "appliance": (100, 110, 120),
    "distractor": (120, 160, 120),
    "target": (220, 30, 30),
}
_FLOOR_RGB = (235, 232, 225)
_OUTSIDE_RGB = (40, 40, 45)
_BLOCKED_RGB = (225, 205, 200)
_GOAL_RGB = (195, 235, 195)


def _to_px(env: Any, xy: np.ndarray, px_per_m: float) -> np.ndarray:
    depth = env.layout.size_m[1]
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    px = (xy[:, 0] + MARGIN_M) * px_per_m
    py = (depth + MARGIN_M - xy[:, 1]) * px_per_m
    return np.stack([px, py], axis=1)


def _static_map(env: Any, px_per_m: float) -> np.ndarray:
    layout = env.layout
    w, d = layout.size_m
    width = int(round((w + 2 * MARGIN_M) * px_per_m))
    height = int(round((d + 2 * MARGIN_M) * px_per_m))
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = _OUTSIDE_RGB
    cv2.fillPoly(
        img, [np.round(_to_px(env, layout.polygon, px_per_m)).astype(np.int32)], _FLOOR_RGB
    )
    # Cells the agent cannot stand on (obstacles inflated by its radius) and success cells.
    navg = layout.nav
    centres = cell_centres(navg.origin, navg.free.shape, navg.grid_m)
    inside = points_in_polygon(centres.reshape(-1, 2), layout.polygon).reshape(navg.free.shape)
    for mask, rgb in ((inside & ~navg.free, _BLOCKED_RGB), (navg.goal, _GOAL_RGB)):
        for i, j in np.argwhere(mask):
            x0, y0 = navg.origin[0] + i * navg.grid_m, navg.origin[1] + j * navg.grid_m
            corners = np.round(
                _to_px(env, [(x0, y0), (x0 + navg.grid_m, y0 + navg.grid_m)], px_per_m)
            )
            p0, p1 = tuple(int(v) for v in corners[0]), tuple(int(v) for v in corners[1])
            cv2.rectangle(img, p0, p1, rgb, thickness=-1)
    parts = [p for p in layout.parts if p.kind not in ("floor", "ceiling")]
    tops = [p.pos[2] + bounding_half_extents(p.shape, p.size)[2] for p in parts]
    for k in np.argsort(tops, kind="stable"):
        part = parts[k]
        rgb = _KIND_RGB.get(part.kind, (128, 128, 128))
        if (
            part.shape in ("cylinder", "ellipsoid")
            and abs(quat_yaw(part.quat)) < 1e-9
            and part.quat[1:3] == (0.0, 0.0)
        ):
            centre = _to_px(env, part.pos[:2], px_per_m)[0]
            radius = max(1, int(round(part.size[0] * px_per_m)))
            cv2.circle(img, tuple(int(v) for v in np.round(centre)), radius, rgb, thickness=-1)
            continue
        half = bounding_half_extents(part.shape, part.size)
        quad = rect_corners(part.pos[0], part.pos[1], half[0], half[1], quat_yaw(part.quat))
        cv2.fillPoly(img, [np.round(_to_px(env, quad, px_per_m)).astype(np.int32)], rgb)
    return img


# Each env's static map (floor, furniture) for its current layout, kept here rather than on
# the env; weak keys, so a closed env's map goes with it.
_STATIC_MAPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def top_down_map(env: Any, px_per_m: float = 40.0) -> np.ndarray:
    """uint8 H x W x 3 (RGB) map of the env's current layout: floor, blocked and success
    cells, furniture footprints, the target (red), the start (blue) and the agent (orange
    arrow along its heading)."""
    env = env.unwrapped
    cache = _STATIC_MAPS.get(env)
    if cache is None or cache[0] is not env.layout or cache[1] != px_per_m:
        cache = (env.layout, px_per_m, _static_map(env, px_per_m))
        _STATIC_MAPS[env] = cache
    img = cache[2].copy()
    start = getattr(env, "start_cell", None)
    if start is not None:
        sxy = _to_px(env, env.layout.nav.cell_centre(start), px_per_m)[0]
        cv2.circle(
            img,
            tuple(int(v) for v in np.round(sxy)),
            max(2, int(0.12 * px_per_m)),
            (40, 90, 220),
            -1,
        )
    pos = _to_px(env, env.position, px_per_m)[0]
    yaw = math.radians(env.yaw_deg)
    tip = pos + 0.35 * px_per_m * np.array([math.cos(yaw), -math.sin(yaw)])
    p0 = tuple(int(v) for v in np.round(pos))
    cv2.circle(img, p0, max(2, int(0.15 * px_per_m)), (240, 140, 20), -1)
    cv2.arrowedLine(img, p0, tuple(int(v) for v in np.round(tip)), (240, 140, 20), 2, tipLength=0.4)
    return img


def draw_trajectory(img: np.ndarray, env: Any, positions: Sequence[Sequence[float]]) -> np.ndarray:
    """Draw world positions (metres, as ``info["position"]``) as a polyline on a map from
    :func:`top_down_map` of the same env; returns a new image."""
    env = env.unwrapped
    w = env.layout.size_m[0]
    px_per_m = img.shape[1] / (w + 2 * MARGIN_M)
    out = img.copy()
    if len(positions) == 0:
        return out
    pts = np.round(_to_px(env, np.asarray(positions, dtype=np.float64), px_per_m)).astype(np.int32)
    if len(pts) > 1:
        cv2.polylines(out, [pts.reshape(-1, 1, 2)], False, (20, 120, 240), 2)
    cv2.circle(out, tuple(int(v) for v in pts[-1]), max(2, int(0.1 * px_per_m)), (20, 120, 240), -1)
    return out


def _best_target_view(env: Any) -> tuple[tuple[int, int], int, float]:
    """Cell, heading and pitch of the best-rated success cell, facing the target."""
    layout = env.layout
    fraction = np.where(layout.nav.goal, layout.nav.goal_fraction, -1.0)
    cell = tuple(int(v) for v in np.unravel_index(int(np.argmax(fraction)), fraction.shape))
    x, y = layout.nav.cell_centre(cell)
    tx, ty, _ = layout.target_centre
    heading = int(round(math.degrees(math.atan2(ty - y, tx - x)) / 45.0)) % 8
    best_pitch, best_visible = 0.0, -1.0
    for pitch in (-60.0, -30.0, 0.0, 30.0, 60.0):
        _, info = env.set_pose(cell, heading, pitch)
        if info["visible_fraction"] > best_visible:
            best_pitch, best_visible = pitch, info["visible_fraction"]
    return cell, heading, best_pitch


def write_preview(
    path: str | Path,
    layout_seed: int | None,
    split: str,
    resolution: int,
    n_frames: int = 4,
    **env_kwargs: Any,
) -> Path:
    """Write a PNG: the layout's top-down map beside ``n_frames`` egocentric frames.

    Frames: the start view, further start-cell views at evenly spaced headings, and last
    the view from the best success cell facing the target. ``layout_seed=None`` previews
    the first seed of ``split``.
    """
    from .env import KitchenSearchEnv

    if layout_seed is None:
        layout_seed = seed_range(split)[0]
    env_kwargs.pop("reward", None)
    env = KitchenSearchEnv(
        resolution=resolution, split=split, layout_seed=layout_seed, **env_kwargs
    )
    try:
        obs, _ = env.reset(seed=0)
        start_cell, start_heading = env.cell, int(round(env.yaw_deg / 45.0))
        frames = [obs]
        n_turns = max(0, n_frames - 2)
        for k in range(1, n_turns + 1):
            heading = (start_heading + round(8 * k / (n_turns + 1))) % 8
            frames.append(env.set_pose(start_cell, heading, 0.0)[0])
        if n_frames >= 2:
            cell, heading, pitch = _best_target_view(env)
            frames.append(env.set_pose(cell, heading, pitch)[0])
        env.set_pose(start_cell, start_heading, 0.0)
        size = 256
        tiles = [
            cv2.resize(f, (size, size), interpolation=cv2.INTER_NEAREST) for f in frames[:n_frames]
        ]
        top = top_down_map(env)
        top = cv2.resize(
            top, (max(1, int(round(top.shape[1] * 2 * size / top.shape[0]))), 2 * size)
        )
        cols = int(math.ceil(len(tiles) / 2))
        grid = np.full((2 * size, cols * size, 3), 255, dtype=np.uint8)
        for k, tile in enumerate(tiles):
            r, c = k % 2, k // 2
            grid[r * size : (r + 1) * size, c * size : (c + 1) * size] = tile
        canvas = np.concatenate([top, grid], axis=1)
        label = f"layout_seed={layout_seed} split={split} {env.layout_config.complexity} target={env.layout_config.target} plan={env.layout.plan}"
        cv2.putText(
            canvas, label, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA
        )
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(path), cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR)):
            raise OSError(f"could not write {path}")
        return path
    finally:
        env.close()
