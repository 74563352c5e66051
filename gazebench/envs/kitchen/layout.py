"""Procedural kitchen layouts for KitchenSearch (pure numpy, no MuJoCo).

A layout is a list of plain-shape parts (box, cylinder, capsule, ellipsoid) plus a
navigation grid. It is a deterministic function of ``(layout_seed, LayoutConfig)``:
the generator draws from ``SeedSequence([seed, attempt])`` and, if the result is not
solvable (no reachable cell from which the target can be seen well enough), tries
the next attempt number. Train and test seeds come from disjoint integer ranges.

World frame: x east, y north, z up; the room's bounding rectangle is
``[0, width] x [0, depth]`` and the floor is z = 0.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from . import grid as nav
from .geometry import (
    IDENTITY_QUAT,
    Quat,
    axis_angle_quat,
    bounding_half_extents,
    box_silhouette_area,
    points_in_polygon,
    quat_mul,
    quat_to_mat,
    quat_yaw,
    quats_to_mats,
    rect_corners,
    rects_overlap,
    segments_hit_boxes,
    yaw_quat,
)

COMPLEXITIES = ("simple", "cluttered", "complex")
TARGETS = ("microwave", "fridge", "toaster", "kettle")
BACKGROUNDS = ("plain", "textured")
SPLITS = ("train", "test")
# Disjoint by construction: a seed's split is a function of its value.
SEED_RANGES = {"train": (0, 2**30), "test": (2**30, 2**31)}
# Names of the procedural materials the renderer provides (MuJoCo builtin textures).
MATERIALS = ("plaster", "tiles", "planks", "grout", "granite", "wood", "ceiling")

WALL_HEIGHT_M = 2.5
WALL_THICKNESS_M = 0.1
COUNTER_HEIGHT_M = 0.9
COUNTER_DEPTH_M = 0.6
UPPER_BOTTOM_M = 1.45
UPPER_TOP_M = 2.15
UPPER_DEPTH_M = 0.35
AGENT_RADIUS_M = 0.2
CAMERA_HEIGHT_M = 1.5
PITCH_LIMIT_DEG = 60.0
PITCH_STEP_DEG = 30.0
MAX_ATTEMPTS = 64

RGBA = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]


def seed_range(split: str) -> tuple[int, int]:
    """Half-open range ``[lo, hi)`` of layout seeds belonging to ``split``."""
    return SEED_RANGES[split]


def seed_split(seed: int) -> str | None:
    """The split a layout seed belongs to, or None when it is in neither range."""
    for split, (lo, hi) in SEED_RANGES.items():
        if lo <= seed < hi:
            return split
    return None


@dataclass(frozen=True)
class LayoutConfig:
    """Everything besides the seed that shapes a layout and its navigation grid."""

    complexity: str = "simple"
    target: str = "microwave"
    obstacles: bool = False
    background: str = "plain"
    grid_m: float = 0.25
    success_distance_m: float = 1.5
    success_visible_fraction: float = 0.05
    fov_deg: float = 90.0


@dataclass(frozen=True)
class Part:
    """One rendered primitive. ``size`` follows MuJoCo: box half sizes, cylinder and
    capsule (radius, half length, 0), ellipsoid semi-axes."""

    kind: str
    shape: str
    pos: Vec3
    size: Vec3
    quat: Quat = IDENTITY_QUAT
    rgba: RGBA = (0.7, 0.7, 0.7, 1.0)
    material: str | None = None
    blocks: bool = False


@dataclass(eq=False)
class NavGrid:
    """Occupancy lattice of one layout (cell (i, j) centre = origin + (i + .5, j + .5) * grid_m)."""

    origin: tuple[float, float]
    grid_m: float
    free: np.ndarray  # bool (nx, ny): agent centre may stand here
    goal: np.ndarray  # bool: success is possible from here (see success_cells)
    goal_fraction: np.ndarray  # float: estimated best visible fraction from each cell
    to_goal_m: np.ndarray  # float: geodesic distance to the nearest goal cell, inf if none
    labels: np.ndarray  # int: connected component of each free cell, -1 if blocked
    start: np.ndarray  # bool: admissible start cells

    def cell_centre(self, cell: tuple[int, int]) -> tuple[float, float]:
        return (
            self.origin[0] + (cell[0] + 0.5) * self.grid_m,
            self.origin[1] + (cell[1] + 0.5) * self.grid_m,
        )


@dataclass(eq=False)
class Layout:
    seed: int
    attempt: int
    config: LayoutConfig
    plan: str  # "rect", "L" or "two_room"
    size_m: tuple[float, float]  # bounding rectangle (width along x, depth along y)
    polygon: np.ndarray  # (M, 2) floor outline, counter-clockwise
    parts: tuple[Part, ...]
    target_parts: tuple[int, ...]  # indices into parts that make up the target
    target_centre: Vec3  # centre of the target's bounding box
    target_half: Vec3  # half extents of that box in the target frame
    target_yaw: float
    nav: NavGrid = field(repr=False)

    @property
    def target_rot(self) -> np.ndarray:
        return quat_to_mat(yaw_quat(self.target_yaw))


# --------------------------------------------------------------------------- colours

_PLAIN = {
    "wall": [(0.92, 0.91, 0.88), (0.88, 0.9, 0.93), (0.93, 0.9, 0.84)],
    "floor": [(0.55, 0.52, 0.48), (0.62, 0.6, 0.58), (0.45, 0.42, 0.4)],
    "cabinet": [(0.95, 0.95, 0.93), (0.75, 0.78, 0.8), (0.6, 0.45, 0.3)],
    "top": [(0.25, 0.25, 0.27), (0.85, 0.85, 0.82), (0.45, 0.4, 0.35)],
    "item": [
        (0.8, 0.15, 0.12),
        (0.15, 0.3, 0.75),
        (0.2, 0.6, 0.25),
        (0.9, 0.8, 0.2),
        (0.95, 0.95, 0.95),
        (0.1, 0.1, 0.1),
    ],
}
_STEEL = (0.7, 0.72, 0.74)
_DARK = (0.06, 0.06, 0.07)
_TARGET_COLOURS = {
    "microwave": [(0.92, 0.92, 0.92), (0.12, 0.12, 0.13), _STEEL],
    "fridge": [(0.95, 0.95, 0.95), _STEEL, (0.12, 0.12, 0.13), (0.93, 0.9, 0.8), (0.6, 0.75, 0.85)],
    "toaster": [_STEEL, (0.75, 0.1, 0.1), (0.93, 0.9, 0.8), (0.12, 0.12, 0.13)],
    "kettle": [_STEEL, (0.75, 0.1, 0.1), (0.95, 0.95, 0.95), (0.12, 0.12, 0.13)],
}


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    """z of the 2-D cross product: > 0 when b turns left from a (a convex corner, CCW)."""
    return float(a[0] * b[1] - a[1] * b[0])


def _rgba(rgb: tuple[float, float, float]) -> RGBA:
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)


def _hsv(h: float, s: float, v: float) -> RGBA:
    i = int(h * 6.0) % 6
    f = h * 6.0 - math.floor(h * 6.0)
    p, q, t = v * (1 - s), v * (1 - f * s), v * (1 - (1 - f) * s)
    rgb = [(v, t, p), (q, v, p), (p, v, t), (p, q, v), (t, p, v), (v, p, q)][i]
    return _rgba(rgb)


# --------------------------------------------------------------------------- builder


@dataclass(eq=False)
class _Edge:
    """A straight wall seen from inside: points p -> q counter-clockwise, normal n inward."""

    p: np.ndarray
    q: np.ndarray
    eligible: bool = True  # may carry counters / a fridge

    def __post_init__(self) -> None:
        # Edges never move once made, so their frame is computed once.
        d = self.q - self.p
        self.length = float(math.hypot(d[0], d[1]))
        self.t = d / self.length
        self.n = np.array([-self.t[1], self.t[0]])
        self.yaw = math.atan2(self.t[1], self.t[0])

    def point(self, a: float, e: float) -> np.ndarray:
        """World xy at ``a`` metres along the wall and ``e`` metres out from it."""
        return self.p + a * self.t + e * self.n


@dataclass(eq=False)
class _Surface:
    """A horizontal rectangle things can be put on."""

    centre: np.ndarray
    half: tuple[float, float]
    yaw: float
    z: float
    taken: list[np.ndarray] = field(default_factory=list)

    @property
    def area(self) -> float:
        return 4.0 * self.half[0] * self.half[1]


class _KitchenBuilder:
    """Draws one candidate layout. Each method adds parts for one kind of furniture."""

    def __init__(self, rng: np.random.Generator, cfg: LayoutConfig) -> None:
        self.rng = rng
        self.cfg = cfg
        self.plain = cfg.complexity == "simple"
        self.parts: list[Part] = []
        self.target_parts: list[int] = []
        self.footprints: list[np.ndarray] = []  # floor quads used for placement clearance
        self.surfaces: list[_Surface] = []
        self.counter_surfaces: list[tuple[_Surface, _Edge]] = []
        self.stove: tuple[_Edge, float, float] | None = None

    # ---- primitives
    def u(self, lo: float, hi: float) -> float:
        # A range its caller checked to be non-empty can come out a rounding error below zero
        # wide (a run of exactly stove_w + 0.6 m): draw from the point, not raise. Valid ranges
        # draw exactly as before, so no existing layout changes.
        if hi < lo:
            if lo - hi > 1e-6:
                raise ValueError(f"layout: empty range [{lo}, {hi}]")
            hi = lo
        return float(self.rng.uniform(lo, hi))

    def choice(self, seq):
        return seq[int(self.rng.integers(len(seq)))]

    def colour(self, role: str, sat: float = 0.5, v: tuple[float, float] = (0.3, 0.95)) -> RGBA:
        if self.plain:
            return _rgba(self.choice(_PLAIN[role]))
        return _hsv(self.u(0, 1), self.u(0, sat), self.u(*v))

    def add(
        self,
        kind: str,
        shape: str,
        pos,
        size,
        quat: Quat = IDENTITY_QUAT,
        rgba: RGBA = (0.7, 0.7, 0.7, 1.0),
        material: str | None = None,
        blocks: bool = False,
        target: bool = False,
    ) -> None:
        if target:
            self.target_parts.append(len(self.parts))
        self.parts.append(
            Part(
                kind="target" if target else kind,
                shape=shape,
                pos=tuple(map(float, pos)),
                size=tuple(map(float, size)),
                quat=tuple(map(float, quat)),
                rgba=tuple(map(float, rgba)),
                material=material,
                blocks=blocks,
            )
        )

    def wall_box(
        self,
        edge: _Edge,
        along: tuple[float, float],
        out: tuple[float, float],
        z: tuple[float, float],
        kind: str,
        rgba: RGBA,
        **kw,
    ) -> None:
        """Box aligned with a wall: ``along`` the wall, ``out`` from it, height ``z`` (m)."""
        (a0, a1), (e0, e1), (z0, z1) = along, out, z
        xy = edge.point((a0 + a1) / 2, (e0 + e1) / 2)
        half = ((a1 - a0) / 2, (e1 - e0) / 2, (z1 - z0) / 2)
        self.add(kind, "box", (xy[0], xy[1], (z0 + z1) / 2), half, yaw_quat(edge.yaw), rgba, **kw)

    def wall_quad(self, edge: _Edge, a0: float, a1: float, e0: float, e1: float) -> np.ndarray:
        xy = edge.point((a0 + a1) / 2, (e0 + e1) / 2)
        return rect_corners(xy[0], xy[1], (a1 - a0) / 2, (e1 - e0) / 2, edge.yaw)

    def material(self, role: str) -> str | None:
        """Textured materials: walls and floor follow ``background``, furniture ``complexity``."""
        if role in ("wall", "floor"):
            if self.cfg.background != "textured":
                return None
            return self.choice(["plaster", "grout"] if role == "wall" else ["tiles", "planks"])
        if self.plain:
            return None
        options = {"cabinet": ["wood", None, None], "top": ["granite", "wood", None]}[role]
        return self.choice(options)

    # ---- floor plan
    def plan(self) -> None:
        cfg = self.cfg
        w, d = round(self.u(4.0, 8.0), 2), round(self.u(4.0, 8.0), 2)
        self.size = (w, d)
        self.keepouts: list[np.ndarray] = []
        rect = np.array([[0, 0], [w, 0], [w, d], [0, d]], dtype=float)
        self.plan_kind = "rect"
        self.dining_area: np.ndarray | None = None
        if cfg.complexity == "complex":
            self.plan_kind = self.choice(["L", "two_room"])
        if self.plan_kind == "L":
            cw, cd = round(self.u(0.35, 0.5) * w, 2), round(self.u(0.35, 0.5) * d, 2)
            poly = np.array([[0, 0], [w, 0], [w, d - cd], [w - cw, d - cd], [w - cw, d], [0, d]])
            # Mirror to put the missing corner in any of the four positions.
            if self.rng.random() < 0.5:
                poly[:, 0] = w - poly[:, 0]
                poly = poly[::-1]
            if self.rng.random() < 0.5:
                poly[:, 1] = d - poly[:, 1]
                poly = poly[::-1]
            self.polygon = poly.astype(float)
            kitchen_edges = self._edges(self.polygon)
        else:
            self.polygon = rect
            kitchen_edges = self._edges(rect)
        self._outer_walls(self._edges(self.polygon))
        if self.plan_kind == "two_room":
            kitchen_edges = self._interior_wall(w, d)
        self.kitchen_edges = kitchen_edges

    @staticmethod
    def _edges(poly: np.ndarray) -> list[_Edge]:
        return [_Edge(poly[k].copy(), poly[(k + 1) % len(poly)].copy()) for k in range(len(poly))]

    def _outer_walls(self, edges: list[_Edge]) -> None:
        rgba = self.colour("wall", sat=0.25, v=(0.7, 0.95))
        mat = self.material("wall")
        h = WALL_THICKNESS_M
        for k, edge in enumerate(edges):
            prev, nxt = edges[k - 1], edges[(k + 1) % len(edges)]
            # Extend past convex corners only, so the walls close without poking into the room.
            ext0 = h if _cross2(prev.t, edge.t) > 0 else 0.0
            ext1 = h if _cross2(edge.t, nxt.t) > 0 else 0.0
            self.wall_box(
                edge,
                (-ext0, edge.length + ext1),
                (-h, 0.0),
                (0.0, WALL_HEIGHT_M),
                "wall",
                rgba,
                material=mat,
                blocks=True,
            )
            self.footprints.append(self.wall_quad(edge, -ext0, edge.length + ext1, -h, 0.0))
        w, d = self.size
        floor_rgba = self.colour("floor", sat=0.4, v=(0.3, 0.7))
        self.add(
            "floor",
            "box",
            (w / 2, d / 2, -0.05),
            (w / 2 + 0.3, d / 2 + 0.3, 0.05),
            rgba=floor_rgba,
            material=self.material("floor"),
        )
        self.add(
            "ceiling",
            "box",
            (w / 2, d / 2, WALL_HEIGHT_M + 0.05),
            (w / 2 + 0.3, d / 2 + 0.3, 0.05),
            rgba=(0.93, 0.93, 0.92, 1.0),
            material="ceiling",
        )
        self.wall_rgba, self.wall_material = rgba, mat

    def _interior_wall(self, w: float, d: float) -> list[_Edge]:
        """Split the rectangle into a kitchen and a dining room joined by one doorway."""
        along_x = w >= d  # split the longer side
        span, other = (w, d) if along_x else (d, w)
        split = round(self.u(0.4, 0.6) * span, 2)
        door_w = round(self.u(1.0, 1.2), 2)
        door0 = round(self.u(1.0, other - 1.0 - door_w), 2)
        h = WALL_THICKNESS_M / 2
        kitchen_low = self.rng.random() < 0.5
        if along_x:
            wall = _Edge(np.array([split, 0.0]), np.array([split, d]))
        else:
            wall = _Edge(np.array([w, split]), np.array([0.0, split]))
        for a0, a1 in ((0.0, door0), (door0 + door_w, other)):
            self.wall_box(
                wall,
                (a0, a1),
                (-h, h),
                (0.0, WALL_HEIGHT_M),
                "wall",
                self.wall_rgba,
                material=self.wall_material,
                blocks=True,
            )
            self.footprints.append(self.wall_quad(wall, a0, a1, -h, h))
        self.wall_box(
            wall,
            (door0, door0 + door_w),
            (-h, h),
            (2.1, WALL_HEIGHT_M),
            "wall",
            self.wall_rgba,
            material=self.wall_material,
        )
        # Keep the doorway and a margin on both sides free of furniture.
        self.keepouts.append(self.wall_quad(wall, door0 - 0.1, door0 + door_w + 0.1, -1.0, 1.0))
        if along_x:
            low = np.array([[0, 0], [split - h, 0], [split - h, d], [0, d]], dtype=float)
            high = np.array([[split + h, 0], [w, 0], [w, d], [split + h, d]], dtype=float)
        else:
            low = np.array([[0, 0], [w, 0], [w, split - h], [0, split - h]], dtype=float)
            high = np.array([[0, split + h], [w, split + h], [w, d], [0, d]], dtype=float)
        kitchen, dining = (low, high) if kitchen_low else (high, low)
        self.dining_area = dining
        self.kitchen_area = kitchen
        edges = self._edges(kitchen)
        for edge in edges:
            mid = (edge.p + edge.q) / 2
            coord = mid[0] if along_x else mid[1]
            # The edge lying on the interior wall carries no counters.
            edge.eligible = abs(coord - split) > 0.2
        return edges

    # ---- counters, appliances, cabinets
    def counters(self) -> bool:
        edges = [e for e in self.kitchen_edges if e.eligible and e.length >= 1.6]
        if not edges:
            return False
        order = self.rng.permutation(len(edges))
        n_walls = min(len(edges), int(self.rng.integers(1, 4)))
        chosen = [edges[k] for k in order[:n_walls]]
        all_edges = self.kitchen_edges
        runs: list[list] = []
        for edge in chosen:
            k = next(i for i, e in enumerate(all_edges) if e is edge)
            prev, nxt = all_edges[k - 1], all_edges[(k + 1) % len(all_edges)]
            done = [r[0] for r in runs]
            a0 = COUNTER_DEPTH_M if (prev in done and _cross2(prev.t, edge.t) > 0) else 0.0
            a1 = edge.length - (
                COUNTER_DEPTH_M if (nxt in done and _cross2(edge.t, nxt.t) > 0) else 0.0
            )
            if a1 - a0 >= 1.2:
                runs.append([edge, a0, a1])
        if not runs:
            return False
        self.cab_rgba = self.colour("cabinet", sat=0.6)
        self.top_rgba = self.colour("top", sat=0.3, v=(0.15, 0.9))
        self.cab_mat, self.top_mat = self.material("cabinet"), self.material("top")
        self.runs = runs

        # Fridge at one end of the longest run, or standing alone against a free wall.
        fridge_w = round(self.u(0.75, 0.9), 2)
        longest = max(runs, key=lambda r: r[2] - r[1])
        if longest[2] - longest[1] >= fridge_w + 1.0:
            edge = longest[0]
            if self.rng.random() < 0.5:
                self.fridge(edge, longest[1], fridge_w)
                longest[1] += fridge_w + 0.02
            else:
                self.fridge(edge, longest[2] - fridge_w, fridge_w)
                longest[2] -= fridge_w + 0.02
        else:
            free_walls = [
                e
                for e in self.kitchen_edges
                if e.eligible and e not in [r[0] for r in runs] and e.length >= fridge_w + 0.4
            ]
            if not free_walls:
                return False
            edge = self.choice(free_walls)
            self.fridge(edge, round(self.u(0.1, edge.length - fridge_w - 0.1), 2), fridge_w)

        # Stove on a run with room for counter on both sides.
        stove_w = 0.76
        options = [r for r in runs if r[2] - r[1] >= stove_w + 0.6]
        stove_span = None
        if options:
            run = self.choice(options)
            s0 = round(self.u(run[1] + 0.3, run[2] - 0.3 - stove_w), 2)
            stove_span = (run[0], s0, s0 + stove_w)
            self.stove_at(run[0], s0, stove_w)

        for run in runs:
            edge, a0, a1 = run
            segments = [(a0, a1)]
            if stove_span is not None and stove_span[0] is edge:
                segments = [(a0, stove_span[1] - 0.01), (stove_span[2] + 0.01, a1)]
            segments = [s for s in segments if s[1] - s[0] >= 0.2]
            for s0, s1 in segments:
                self.counter_segment(edge, s0, s1)
            over_stove = stove_span is not None and stove_span[0] is edge
            if self.rng.random() < (0.7 if self.plain else 0.85) or over_stove:
                for s0, s1 in segments:
                    self.upper_cabinet(edge, s0, s1, UPPER_BOTTOM_M)
        self.stove = stove_span
        self.sink()
        return True

    def fridge(self, edge: _Edge, a0: float, width: float) -> None:
        is_target = self.cfg.target == "fridge"
        body = _rgba(self.choice(_TARGET_COLOURS["fridge"]))
        depth, height = round(self.u(0.66, 0.74), 2), round(self.u(1.75, 1.95), 2)
        a1 = a0 + width
        kw = {"target": is_target}
        self.wall_box(
            edge, (a0, a1), (0.02, depth), (0.0, height), "fridge", body, blocks=True, **kw
        )
        split = round(height * self.u(0.6, 0.7), 2)
        # Door gap line and two vertical handles on the front.
        self.wall_box(
            edge,
            (a0 + 0.02, a1 - 0.02),
            (depth, depth + 0.004),
            (split - 0.006, split + 0.006),
            "fridge",
            _rgba(_DARK),
            **kw,
        )
        handle = _rgba(self.choice([_STEEL, _DARK]))
        ha = a0 + 0.07 if self.rng.random() < 0.5 else a1 - 0.1
        self.wall_box(
            edge,
            (ha, ha + 0.03),
            (depth, depth + 0.05),
            (split + 0.1, split + 0.5),
            "fridge",
            handle,
            **kw,
        )
        self.wall_box(
            edge,
            (ha, ha + 0.03),
            (depth, depth + 0.05),
            (split - 0.45, split - 0.1),
            "fridge",
            handle,
            **kw,
        )
        self.footprints.append(self.wall_quad(edge, a0, a1, 0.0, depth + 0.05))

    def stove_at(self, edge: _Edge, a0: float, width: float) -> None:
        a1 = a0 + width
        body = _rgba(self.choice([_STEEL, (0.92, 0.92, 0.92), (0.15, 0.15, 0.16)]))
        self.wall_box(
            edge,
            (a0, a1),
            (0.0, COUNTER_DEPTH_M),
            (0.0, COUNTER_HEIGHT_M - 0.02),
            "stove",
            body,
            blocks=True,
        )
        self.wall_box(
            edge,
            (a0, a1),
            (0.0, COUNTER_DEPTH_M),
            (COUNTER_HEIGHT_M - 0.02, COUNTER_HEIGHT_M),
            "stove",
            _rgba(_DARK),
        )
        self.wall_box(
            edge,
            (a0 + 0.08, a1 - 0.08),
            (COUNTER_DEPTH_M, COUNTER_DEPTH_M + 0.005),
            (0.2, 0.62),
            "stove",
            (0.1, 0.1, 0.12, 1.0),
        )
        # Oven handle: a horizontal capsule along the wall direction.
        xy = edge.point(width / 2 + a0, COUNTER_DEPTH_M + 0.04)
        q = quat_mul(yaw_quat(edge.yaw), axis_angle_quat((0.0, 1.0, 0.0), math.pi / 2))
        self.add(
            "stove", "capsule", (xy[0], xy[1], 0.7), (0.012, width / 2 - 0.1, 0), q, _rgba(_STEEL)
        )
        for da, de in ((0.2, 0.17), (0.2, 0.43), (0.56, 0.17), (0.56, 0.43)):
            xy = edge.point(a0 + da, de)
            self.add(
                "stove",
                "cylinder",
                (xy[0], xy[1], COUNTER_HEIGHT_M + 0.004),
                (0.085, 0.004, 0),
                rgba=(0.22, 0.22, 0.24, 1.0),
            )
        self.footprints.append(self.wall_quad(edge, a0, a1, 0.0, COUNTER_DEPTH_M + 0.05))

    def counter_segment(self, edge: _Edge, a0: float, a1: float) -> None:
        top_z = COUNTER_HEIGHT_M
        self.wall_box(
            edge,
            (a0, a1),
            (0.0, COUNTER_DEPTH_M - 0.06),
            (0.0, 0.1),
            "counter",
            (0.12, 0.12, 0.12, 1.0),
            blocks=True,
        )
        self.wall_box(
            edge,
            (a0, a1),
            (0.0, COUNTER_DEPTH_M - 0.03),
            (0.1, top_z - 0.04),
            "counter",
            self.cab_rgba,
            material=self.cab_mat,
        )
        self.wall_box(
            edge,
            (a0, a1),
            (0.0, COUNTER_DEPTH_M),
            (top_z - 0.04, top_z),
            "counter",
            self.top_rgba,
            material=self.top_mat,
        )
        self.door_fronts(
            edge, a0, a1, COUNTER_DEPTH_M - 0.03, 0.12, top_z - 0.06, handle_z=top_z - 0.12
        )
        self.footprints.append(self.wall_quad(edge, a0, a1, 0.0, COUNTER_DEPTH_M))
        surface = _Surface(
            centre=edge.point((a0 + a1) / 2, COUNTER_DEPTH_M / 2),
            half=((a1 - a0) / 2 - 0.02, COUNTER_DEPTH_M / 2 - 0.02),
            yaw=edge.yaw,
            z=top_z,
        )
        self.surfaces.append(surface)
        self.counter_surfaces.append((surface, edge))

    def door_fronts(
        self, edge: _Edge, a0: float, a1: float, e: float, z0: float, z1: float, handle_z: float
    ) -> None:
        """Door gaps and handles: detail that makes cabinets look like cabinets."""
        n_doors = max(1, int(round((a1 - a0) / 0.55)))
        width = (a1 - a0) / n_doors
        handle = _rgba(self.choice([_STEEL, _DARK, (0.75, 0.65, 0.4)]))
        for k in range(n_doors):
            if k > 0:
                g = a0 + k * width
                self.wall_box(
                    edge,
                    (g - 0.004, g + 0.004),
                    (e, e + 0.003),
                    (z0, z1),
                    "cabinet",
                    (0.1, 0.1, 0.1, 1.0),
                )
            centre = a0 + (k + 0.5) * width
            self.wall_box(
                edge,
                (centre - 0.06, centre + 0.06),
                (e, e + 0.02),
                (handle_z - 0.008, handle_z + 0.008),
                "cabinet",
                handle,
            )

    def upper_cabinet(self, edge: _Edge, a0: float, a1: float, z0: float) -> None:
        self.wall_box(
            edge,
            (a0, a1),
            (0.0, UPPER_DEPTH_M),
            (z0, UPPER_TOP_M),
            "cabinet",
            self.cab_rgba,
            material=self.cab_mat,
        )
        if UPPER_TOP_M - z0 > 0.2:
            self.door_fronts(
                edge, a0, a1, UPPER_DEPTH_M, z0 + 0.02, UPPER_TOP_M - 0.02, handle_z=z0 + 0.07
            )

    def sink(self) -> None:
        options = [(s, e) for s, e in self.counter_surfaces if s.half[0] >= 0.5]
        if not options:
            return
        surface, edge = self.choice(options)
        c, s = math.cos(surface.yaw), math.sin(surface.yaw)
        along = self.u(-surface.half[0] + 0.4, surface.half[0] - 0.4)
        centre = surface.centre + along * np.array([c, s])
        self.add(
            "sink",
            "box",
            (centre[0], centre[1], COUNTER_HEIGHT_M + 0.002),
            (0.36, 0.22, 0.003),
            yaw_quat(surface.yaw),
            (0.35, 0.36, 0.38, 1.0),
        )
        self.add(
            "sink",
            "box",
            (centre[0], centre[1], COUNTER_HEIGHT_M + 0.004),
            (0.3, 0.17, 0.002),
            yaw_quat(surface.yaw),
            (0.15, 0.15, 0.16, 1.0),
        )
        tap = centre - 0.22 * edge.n
        self.add(
            "sink",
            "cylinder",
            (tap[0], tap[1], COUNTER_HEIGHT_M + 0.13),
            (0.015, 0.13, 0),
            rgba=_rgba(_STEEL),
        )
        spout = tap + 0.08 * edge.n
        q = quat_mul(
            yaw_quat(edge.yaw + math.pi / 2), axis_angle_quat((0.0, 1.0, 0.0), math.pi / 2)
        )
        self.add(
            "sink",
            "capsule",
            (spout[0], spout[1], COUNTER_HEIGHT_M + 0.25),
            (0.012, 0.08, 0),
            q,
            _rgba(_STEEL),
        )
        surface.taken.append(rect_corners(centre[0], centre[1], 0.38, 0.3, surface.yaw))

    # ---- appliances on counters (target or not)
    def place_on_counter(
        self, width: float, depth: float, against_wall: bool
    ) -> tuple[_Edge, np.ndarray] | None:
        """A free spot on a counter for an appliance footprint; returns (wall edge, centre xy)."""
        options = [(s, e) for s, e in self.counter_surfaces if 2 * s.half[0] >= width + 0.1]
        for _ in range(20):
            if not options:
                return None
            surface, edge = self.choice(options)
            c, s = math.cos(surface.yaw), math.sin(surface.yaw)
            along = self.u(-surface.half[0] + width / 2 + 0.02, surface.half[0] - width / 2 - 0.02)
            # Against the wall (microwave) or near the front edge (toaster, kettle).
            e = 0.04 + depth / 2 if against_wall else COUNTER_DEPTH_M - 0.1 - depth / 2
            centre = surface.centre + along * np.array([c, s]) + (e - COUNTER_DEPTH_M / 2) * edge.n
            quad = rect_corners(centre[0], centre[1], width / 2, depth / 2, surface.yaw)
            if any(rects_overlap(quad, other, 0.03) for other in surface.taken):
                continue
            surface.taken.append(quad)
            return edge, centre
        return None

    def microwave(self, target: bool, over_stove: bool) -> bool:
        body = _rgba(self.choice(_TARGET_COLOURS["microwave"]))
        if over_stove and self.stove is not None:
            edge, s0, s1 = self.stove
            w, d, h = 0.76, 0.4, 0.4
            centre = edge.point((s0 + s1) / 2, d / 2)
            z0 = UPPER_BOTTOM_M
            # The cabinet above an over-the-range microwave is shortened.
            self.upper_cabinet(edge, s0, s1, z0 + h + 0.01)
        else:
            w, d, h = (
                round(self.u(0.48, 0.58), 2),
                round(self.u(0.36, 0.42), 2),
                round(self.u(0.28, 0.34), 2),
            )
            spot = self.place_on_counter(w, d, against_wall=True)
            if spot is None:
                return False
            edge, centre = spot
            z0 = COUNTER_HEIGHT_M
        yaw = edge.yaw

        # Local frame: x along the wall, y out of the wall (front face at +d/2).
        def box(lx, ly, lz, hx, hy, hz, rgba):
            c, s = math.cos(yaw), math.sin(yaw)
            pos = (centre[0] + c * lx - s * ly, centre[1] + s * lx + c * ly, z0 + h / 2 + lz)
            self.add("appliance", "box", pos, (hx, hy, hz), yaw_quat(yaw), rgba, target=target)

        box(0, 0, 0, w / 2, d / 2, h / 2, body)
        door_w = 0.68 * w
        box(
            -w / 2 + door_w / 2 + 0.02,
            d / 2 + 0.004,
            0,
            door_w / 2 - 0.02,
            0.004,
            h / 2 - 0.03,
            (0.2, 0.2, 0.22, 1.0),
        )
        box(
            -w / 2 + door_w / 2,
            d / 2 + 0.008,
            0,
            door_w / 2 - 0.07,
            0.004,
            h / 2 - 0.07,
            _rgba(_DARK),
        )
        panel = (0.3, 0.3, 0.32, 1.0) if body[0] > 0.5 else (0.55, 0.55, 0.58, 1.0)
        box(
            w / 2 - (w - door_w) / 2,
            d / 2 + 0.004,
            0,
            (w - door_w) / 2 - 0.02,
            0.004,
            h / 2 - 0.03,
            panel,
        )
        box(-w / 2 + door_w - 0.03, d / 2 + 0.02, 0, 0.01, 0.012, h / 2 - 0.06, _rgba(_STEEL))
        return True

    def toaster(self, target: bool) -> bool:
        w, d, h = (
            round(self.u(0.3, 0.36), 2),
            round(self.u(0.2, 0.24), 2),
            round(self.u(0.2, 0.24), 2),
        )
        spot = self.place_on_counter(w, d, against_wall=False)
        if spot is None:
            return False
        edge, centre = spot
        body = _rgba(self.choice(_TARGET_COLOURS["toaster"]))
        q = yaw_quat(edge.yaw)
        z = COUNTER_HEIGHT_M
        c, s = math.cos(edge.yaw), math.sin(edge.yaw)
        self.add(
            "appliance",
            "box",
            (centre[0], centre[1], z + h / 2),
            (w / 2, d / 2, h / 2),
            q,
            body,
            target=target,
        )
        for k in (-1, 1):
            off = k * d / 5
            pos = (centre[0] - s * off, centre[1] + c * off, z + h + 0.002)
            self.add(
                "appliance",
                "box",
                pos,
                (w / 2 - 0.04, 0.012, 0.003),
                q,
                _rgba(_DARK),
                target=target,
            )
        lever = (centre[0] + c * (w / 2 + 0.012), centre[1] + s * (w / 2 + 0.012), z + h * 0.7)
        self.add("appliance", "box", lever, (0.012, 0.02, 0.012), q, _rgba(_DARK), target=target)
        return True

    def kettle(self, target: bool) -> bool:
        r, hh = round(self.u(0.1, 0.12), 3), round(self.u(0.12, 0.14), 3)
        spot = self.place_on_counter(2 * r + 0.1, 2 * r + 0.04, against_wall=False)
        if spot is None:
            return False
        edge, centre = spot
        body = _rgba(self.choice(_TARGET_COLOURS["kettle"]))
        z = COUNTER_HEIGHT_M
        self.add(
            "appliance",
            "cylinder",
            (centre[0], centre[1], z + hh),
            (r, hh, 0),
            rgba=body,
            target=target,
        )
        self.add(
            "appliance",
            "cylinder",
            (centre[0], centre[1], z + 2 * hh + 0.01),
            (r * 0.55, 0.01, 0),
            rgba=_rgba(_DARK),
            target=target,
        )
        c, s = math.cos(edge.yaw), math.sin(edge.yaw)
        # Handle on one side, spout on the other, both along the wall.
        hpos = (centre[0] - c * (r + 0.03), centre[1] - s * (r + 0.03), z + 1.2 * hh)
        self.add(
            "appliance",
            "box",
            hpos,
            (0.015, 0.015, 0.7 * hh),
            yaw_quat(edge.yaw),
            _rgba(_DARK),
            target=target,
        )
        spos = (centre[0] + c * (r + 0.03), centre[1] + s * (r + 0.03), z + 1.3 * hh)
        q = quat_mul(yaw_quat(edge.yaw), axis_angle_quat((0.0, 1.0, 0.0), math.pi / 4))
        self.add("appliance", "capsule", spos, (0.018, 0.05, 0), q, body, target=target)
        return True

    def appliances(self) -> bool:
        """The target first (it must fit), then the other small appliances."""
        target = self.cfg.target
        if target == "microwave":
            if not self.microwave(
                True, over_stove=self.stove is not None and self.rng.random() < 0.35
            ):
                return False
        elif target == "toaster":
            if not self.toaster(True):
                return False
        elif target == "kettle":
            if not self.kettle(True):
                return False
        if target != "microwave" and self.rng.random() < 0.6:
            self.microwave(False, over_stove=self.stove is not None and self.rng.random() < 0.3)
        if target != "toaster" and self.rng.random() < 0.4:
            self.toaster(False)
        if target != "kettle" and self.rng.random() < 0.4:
            self.kettle(False)
        if self.stove is not None and not any(
            p.kind == "target" and p.pos[2] > 1.4 for p in self.parts
        ):
            edge, s0, s1 = self.stove
            if not any(p.kind == "appliance" and p.pos[2] > 1.4 for p in self.parts):
                # Extractor hood where no microwave hangs over the stove.
                self.wall_box(edge, (s0, s1), (0.0, 0.5), (1.75, 1.9), "stove", _rgba(_STEEL))
                self.wall_box(
                    edge,
                    (s0 + 0.25, s1 - 0.25),
                    (0.0, 0.25),
                    (1.9, WALL_HEIGHT_M),
                    "stove",
                    _rgba(_STEEL),
                )
        return True

    # ---- free-standing furniture
    def free_spot(
        self,
        hx: float,
        hy: float,
        clearance: float,
        area: np.ndarray | None = None,
        tries: int = 30,
    ) -> tuple[np.ndarray, float] | None:
        """A floor position for a rectangle with ``clearance`` to every footprint."""
        poly = self.polygon if area is None else area
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        for _ in range(tries):
            yaw = self.choice([0.0, math.pi / 2]) if self.rng.random() < 0.8 else self.u(0, math.pi)
            centre = np.array([self.u(lo[0], hi[0]), self.u(lo[1], hi[1])])
            quad = rect_corners(centre[0], centre[1], hx, hy, yaw)
            grown = rect_corners(centre[0], centre[1], hx + clearance, hy + clearance, yaw)
            if (
                not points_in_polygon(grown, poly).all()
                or not points_in_polygon(quad, self.polygon).all()
            ):
                continue
            if any(
                rects_overlap(quad, other, clearance) for other in self.footprints + self.keepouts
            ):
                continue
            return centre, yaw
        return None

    def local_box(
        self,
        centre,
        yaw: float,
        offset: tuple[float, float],
        z: tuple[float, float],
        half_xy: tuple[float, float],
        kind: str,
        rgba: RGBA,
        shape: str = "box",
        **kw,
    ) -> None:
        """Box (or upright cylinder of radius half_xy[0]) at ``offset`` in a yawed frame."""
        (lx, ly), (z0, z1), (hx, hy) = offset, z, half_xy
        c, s = math.cos(yaw), math.sin(yaw)
        pos = (centre[0] + c * lx - s * ly, centre[1] + s * lx + c * ly, (z0 + z1) / 2)
        if shape == "cylinder":
            self.add(kind, "cylinder", pos, (hx, (z1 - z0) / 2, 0), rgba=rgba, **kw)
        else:
            self.add(kind, "box", pos, (hx, hy, (z1 - z0) / 2), yaw_quat(yaw), rgba, **kw)

    def island(self) -> None:
        p = {"simple": 0.3, "cluttered": 0.5, "complex": 0.4}[self.cfg.complexity]
        if self.rng.random() >= p:
            return
        hx, hy = self.u(0.6, 0.9), self.u(0.35, 0.45)
        area = getattr(self, "kitchen_area", None)
        spot = self.free_spot(hx, hy, 1.0, area)
        if spot is None:
            return
        centre, yaw = spot
        self.local_box(
            centre,
            yaw,
            (0, 0),
            (0.0, 0.1),
            (hx - 0.06, hy - 0.06),
            "island",
            (0.12, 0.12, 0.12, 1.0),
            blocks=True,
        )
        self.local_box(
            centre,
            yaw,
            (0, 0),
            (0.1, COUNTER_HEIGHT_M - 0.04),
            (hx - 0.03, hy - 0.03),
            "island",
            self.cab_rgba,
            material=self.cab_mat,
        )
        self.local_box(
            centre,
            yaw,
            (0, 0),
            (COUNTER_HEIGHT_M - 0.04, COUNTER_HEIGHT_M),
            (hx, hy),
            "island",
            self.top_rgba,
            material=self.top_mat,
        )
        self.footprints.append(rect_corners(centre[0], centre[1], hx, hy, yaw))
        self.surfaces.append(_Surface(centre, (hx - 0.03, hy - 0.03), yaw, COUNTER_HEIGHT_M))

    def table(self) -> None:
        hx, hy, top = self.u(0.45, 0.7), self.u(0.35, 0.45), 0.75
        spot = self.free_spot(hx, hy + 0.35, 0.7, self.dining_area)
        if spot is None:
            return
        centre, yaw = spot
        wood = self.colour("cabinet", sat=0.5, v=(0.25, 0.9))
        mat = self.material("top")
        self.local_box(
            centre,
            yaw,
            (0, 0),
            (top - 0.04, top),
            (hx, hy),
            "table",
            wood,
            material=mat,
            blocks=True,
        )
        for sx in (-1, 1):
            for sy in (-1, 1):
                self.local_box(
                    centre,
                    yaw,
                    (sx * (hx - 0.06), sy * (hy - 0.06)),
                    (0.0, top - 0.04),
                    (0.025, 0.025),
                    "table",
                    wood,
                    shape="cylinder",
                )
        self.footprints.append(rect_corners(centre[0], centre[1], hx, hy + 0.35, yaw))
        self.surfaces.append(_Surface(centre, (hx - 0.03, hy - 0.03), yaw, top))
        chair_rgba = self.colour("cabinet", sat=0.6, v=(0.2, 0.9))
        seats = [(-hx / 2, -1), (hx / 2, 1), (hx / 2, -1), (-hx / 2, 1)]
        for lx, side in seats[: int(self.rng.integers(2, 5))]:
            self.chair(centre, yaw, lx, side * (hy + 0.08), side, chair_rgba)

    def chair(self, centre, yaw, lx, ly, side, rgba) -> None:
        c, s = math.cos(yaw), math.sin(yaw)
        seat = np.array([centre[0] + c * lx - s * ly, centre[1] + s * lx + c * ly])
        self.local_box(seat, yaw, (0, 0), (0.43, 0.46), (0.21, 0.21), "chair", rgba, blocks=True)
        self.local_box(seat, yaw, (0, side * 0.19), (0.46, 0.9), (0.2, 0.02), "chair", rgba)
        for sx in (-1, 1):
            for sy in (-1, 1):
                self.local_box(
                    seat, yaw, (sx * 0.18, sy * 0.18), (0.0, 0.43), (0.015, 0.015), "chair", rgba
                )

    def occluders(self) -> None:
        """Tall shelves and partitions that hide parts of the room (complex only)."""
        for _ in range(int(self.rng.integers(1, 4))):
            shelf = self.rng.random() < 0.6
            hx, hy = (self.u(0.4, 0.7), 0.18) if shelf else (self.u(0.5, 0.8), 0.04)
            spot = self.free_spot(hx, hy, 0.8)
            if spot is None:
                continue
            centre, yaw = spot
            height = self.u(1.8, 2.1)
            rgba = self.colour("cabinet", sat=0.6)
            self.local_box(
                centre,
                yaw,
                (0, 0),
                (0.0, height),
                (hx, hy),
                "occluder",
                rgba,
                material=self.material("cabinet"),
                blocks=True,
            )
            if shelf:
                for z in np.linspace(0.4, height - 0.3, 3):
                    self.local_box(
                        centre,
                        yaw,
                        (0, 0),
                        (z, z + 0.03),
                        (hx + 0.005, hy + 0.005),
                        "occluder",
                        (0.15, 0.15, 0.15, 1.0),
                    )
            self.footprints.append(rect_corners(centre[0], centre[1], hx, hy, yaw))

    def floor_obstacles(self) -> None:
        for _ in range(int(self.rng.integers(2, 6))):
            if self.rng.random() < 0.5:
                hx, hy, hz = self.u(0.15, 0.3), self.u(0.15, 0.3), self.u(0.12, 0.3)
                spot = self.free_spot(hx, hy, 0.7)
                if spot is None:
                    continue
                centre, yaw = spot
                rgba = _hsv(self.u(0.05, 0.12), self.u(0.3, 0.6), self.u(0.4, 0.8))  # cardboard
                self.local_box(
                    centre, yaw, (0, 0), (0.0, 2 * hz), (hx, hy), "obstacle", rgba, blocks=True
                )
                self.footprints.append(rect_corners(centre[0], centre[1], hx, hy, yaw))
            else:
                r, hz = self.u(0.15, 0.22), self.u(0.2, 0.35)
                spot = self.free_spot(r, r, 0.7)
                if spot is None:
                    continue
                centre, _ = spot
                self.local_box(
                    centre,
                    0.0,
                    (0, 0),
                    (0.0, 2 * hz),
                    (r, r),
                    "obstacle",
                    self.colour("item"),
                    shape="cylinder",
                    blocks=True,
                )
                self.footprints.append(rect_corners(centre[0], centre[1], r, r, 0.0))

    def distractors(self) -> None:
        lo, hi = {"simple": (3, 7), "cluttered": (12, 25), "complex": (8, 17)}[self.cfg.complexity]
        if not self.surfaces:
            return
        weights = np.array([s.area for s in self.surfaces])
        weights /= weights.sum()
        for _ in range(int(self.rng.integers(lo, hi))):
            surface = self.surfaces[int(self.rng.choice(len(self.surfaces), p=weights))]
            kind = self.choice(["mug", "bowl", "bottle", "box"])
            radius = {"mug": 0.07, "bowl": 0.12, "bottle": 0.05, "box": 0.13}[kind]
            for _ in range(6):
                lx = (
                    self.u(-surface.half[0] + radius, surface.half[0] - radius)
                    if surface.half[0] > radius
                    else 0.0
                )
                ly = (
                    self.u(-surface.half[1] + radius, surface.half[1] - radius)
                    if surface.half[1] > radius
                    else 0.0
                )
                c, s = math.cos(surface.yaw), math.sin(surface.yaw)
                xy = surface.centre + np.array([c * lx - s * ly, s * lx + c * ly])
                quad = rect_corners(xy[0], xy[1], radius, radius, 0.0)
                if any(rects_overlap(quad, other, 0.01) for other in surface.taken):
                    continue
                surface.taken.append(quad)
                self.item(kind, xy, surface.z)
                break

    def item(self, kind: str, xy: np.ndarray, z: float) -> None:
        rgba = self.colour("item", sat=0.9, v=(0.15, 0.95))
        yaw = self.u(0, 2 * math.pi)
        if kind == "mug":
            r, h = self.u(0.035, 0.05), self.u(0.04, 0.055)
            self.add("distractor", "cylinder", (xy[0], xy[1], z + h), (r, h, 0), rgba=rgba)
            hp = xy + (r + 0.012) * np.array([math.cos(yaw), math.sin(yaw)])
            self.add(
                "distractor",
                "box",
                (hp[0], hp[1], z + h),
                (0.012, 0.006, 0.6 * h),
                yaw_quat(yaw),
                rgba,
            )
        elif kind == "bowl":
            r = self.u(0.07, 0.11)
            self.add(
                "distractor",
                "ellipsoid",
                (xy[0], xy[1], z + 0.02),
                (r, r, self.u(0.035, 0.05)),
                rgba=rgba,
            )
        elif kind == "bottle":
            r, h = self.u(0.028, 0.04), self.u(0.08, 0.12)
            self.add("distractor", "cylinder", (xy[0], xy[1], z + h), (r, h, 0), rgba=rgba)
            self.add(
                "distractor",
                "cylinder",
                (xy[0], xy[1], z + 2 * h + 0.03),
                (0.4 * r, 0.03, 0),
                rgba=rgba,
            )
        else:
            half = (self.u(0.04, 0.1), self.u(0.03, 0.06), self.u(0.06, 0.14))
            self.add("distractor", "box", (xy[0], xy[1], z + half[2]), half, yaw_quat(yaw), rgba)

    def build(self) -> bool:
        self.plan()
        if not self.counters():
            return False
        if not self.appliances():
            return False
        self.island()
        self.table()
        if self.cfg.complexity == "complex":
            self.occluders()
        if self.cfg.obstacles:
            self.floor_obstacles()
        self.distractors()
        return bool(self.target_parts)


# --------------------------------------------------------------------------- navigation


def _target_box(parts: tuple[Part, ...], indices: tuple[int, ...]) -> tuple[Vec3, Vec3, float]:
    """Bounding box of the target's parts in the target frame: (centre, half extents, yaw)."""
    # Align with the first box part (all the target's boxes share its yaw, so they are
    # axis-aligned in this frame, which keeps the mask test cheap).
    yaw = next((quat_yaw(parts[k].quat) for k in indices if parts[k].shape == "box"), 0.0)
    rot = quat_to_mat(yaw_quat(yaw))
    pts = []
    for k in indices:
        part = parts[k]
        half = bounding_half_extents(part.shape, part.size)
        corners = (
            np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        )
        world = corners @ quat_to_mat(part.quat).T + np.asarray(part.pos)
        pts.append(world @ rot)  # into the target frame
    pts = np.concatenate(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = rot @ ((lo + hi) / 2)
    return tuple(float(v) for v in centre), tuple(float(v) for v in (hi - lo) / 2), yaw


def footprints(parts: tuple[Part, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Floor footprints of the blocking parts: (K, 5) rectangles and (L, 3) circles."""
    rects, circles = [], []
    for part in parts:
        if not part.blocks:
            continue
        if part.shape == "cylinder":
            circles.append((part.pos[0], part.pos[1], part.size[0]))
        else:
            half = bounding_half_extents(part.shape, part.size)
            rects.append((part.pos[0], part.pos[1], half[0], half[1], quat_yaw(part.quat)))
    return np.array(rects, dtype=float).reshape(-1, 5), np.array(circles, dtype=float).reshape(
        -1, 3
    )


@functools.cache
def _pitch_options_deg() -> np.ndarray:
    n = int(PITCH_LIMIT_DEG // PITCH_STEP_DEG)
    return np.arange(-n, n + 1) * PITCH_STEP_DEG


def _silhouette_area(part: Part, u: np.ndarray) -> np.ndarray:
    """Orthographic silhouette area of a box or upright cylinder seen along unit ``u`` (N x 3)."""
    rot = quat_to_mat(part.quat)
    if part.shape == "cylinder":
        r, h = part.size[0], part.size[1]
        cos_axis = np.abs(u @ rot[:, 2])
        return (
            4.0 * r * h * np.sqrt(np.clip(1.0 - cos_axis**2, 0.0, 1.0)) + math.pi * r * r * cos_axis
        )
    return box_silhouette_area(u, rot, bounding_half_extents(part.shape, part.size))


@functools.cache
def _view_bases() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors of every (heading, reachable pitch) view."""
    fwd, right, up = [], [], []
    for yaw in np.radians(np.arange(8) * 45.0):
        for pitch in np.radians(_pitch_options_deg()):
            f = np.array(
                [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
            )
            r = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
            fwd.append(f)
            right.append(r)
            up.append(np.cross(r, f))
    return np.array(fwd), np.array(right), np.array(up)


def estimated_visible_fraction(cam_xy: np.ndarray, body: Part, fov_deg: float) -> np.ndarray:
    """Analytic estimate of the frame fraction the target's main body covers from each
    camera position (N x 2, at camera height), for the best of the 8 headings x
    reachable pitches.

    Per view: the body's corners are projected to the image plane; their bounding
    rectangle, clipped to the frame, times a fill factor gives the covered area. The
    fill factor is the body's projected area (orthographic silhouette / distance^2,
    times 1/cos^3 of the off-axis angle: the image-plane area per solid angle of a
    pinhole camera) over its unclipped bounding rectangle. Occlusion is ignored here;
    the centre ray is checked separately (line of sight). Small protrusions (handles,
    door panels) are left out, which errs on the side of fewer success cells.
    """
    cam = np.column_stack([cam_xy, np.full(len(cam_xy), CAMERA_HEIGHT_M)])
    centre = np.asarray(body.pos)
    v = centre - cam
    dist = np.linalg.norm(v, axis=1)
    area = _silhouette_area(body, v / dist[:, None])  # (N,)
    half = bounding_half_extents(body.shape, body.size)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = (signs * half) @ quat_to_mat(body.quat).T + centre  # (8, 3)
    rel = corners[None, :, :] - cam[:, None, :]  # (N, 8, 3)
    fwd, right, up = _view_bases()  # (V, 3) each
    tan_half = math.tan(math.radians(fov_deg) / 2)
    zc = rel @ fwd.T  # (N, 8, V)
    valid = np.all(zc > 0.05, axis=1)  # every corner in front of the camera
    with np.errstate(divide="ignore", invalid="ignore"):
        px = (rel @ right.T) / zc / tan_half  # normalised image coords, frame = [-1, 1]^2
        py = (rel @ up.T) / zc / tan_half
        x0, x1 = px.min(axis=1), px.max(axis=1)
        y0, y1 = py.min(axis=1), py.max(axis=1)
        clipped = np.clip(np.minimum(x1, 1) - np.maximum(x0, -1), 0, None) * np.clip(
            np.minimum(y1, 1) - np.maximum(y0, -1), 0, None
        )
        cos_off = np.clip((v @ fwd.T) / dist[:, None], 1e-6, 1.0)  # (N, V)
        projected = area[:, None] / (dist[:, None] ** 2 * cos_off**3 * tan_half**2)
        fill = np.clip(projected / ((x1 - x0) * (y1 - y0)), 0.0, 1.0)
        fraction = np.where(valid, clipped * fill / 4.0, 0.0)
    return np.nan_to_num(fraction).max(axis=1)


def line_of_sight(
    cam_xy: np.ndarray, point: Vec3, parts: tuple[Part, ...], skip: set[int]
) -> np.ndarray:
    """Whether the segment from each camera position (N x 2) to ``point`` is clear of
    every part not in ``skip`` (parts approximated by their bounding boxes)."""
    start = np.column_stack([cam_xy, np.full(len(cam_xy), CAMERA_HEIGHT_M)])
    keep = [k for k, p in enumerate(parts) if k not in skip and p.kind not in ("floor", "ceiling")]
    centres = np.array([parts[k].pos for k in keep])
    rots = quats_to_mats([parts[k].quat for k in keep])
    halves = np.array([bounding_half_extents(parts[k].shape, parts[k].size) for k in keep])
    blocked = segments_hit_boxes(start, np.asarray(point, dtype=float), centres, rots, halves)
    return ~blocked.any(axis=1)


def navigation_grid(
    parts: tuple[Part, ...],
    polygon: np.ndarray,
    size_m: tuple[float, float],
    target_parts: tuple[int, ...],
    target_centre: Vec3,
    cfg: LayoutConfig,
) -> NavGrid:
    """Occupancy grid, success cells, distances to them and admissible starts."""
    g = cfg.grid_m
    shape = (int(math.ceil(size_m[0] / g - 1e-9)), int(math.ceil(size_m[1] / g - 1e-9)))
    rects, circles = footprints(parts)
    free = nav.occupancy_grid(polygon, rects, circles, (0.0, 0.0), shape, g, AGENT_RADIUS_M)
    centres = nav.cell_centres((0.0, 0.0), shape, g)
    floor_dist = np.linalg.norm(centres - np.asarray(target_centre[:2]), axis=-1)

    # Success cells: close enough, centre ray unobstructed, estimated coverage enough.
    near = free & (floor_dist <= cfg.success_distance_m)
    fraction = np.zeros(shape)
    idx = np.argwhere(near)
    if len(idx):
        xy = centres[idx[:, 0], idx[:, 1]]
        body = parts[target_parts[0]]  # the main body is added first
        est = estimated_visible_fraction(xy, body, cfg.fov_deg)
        visible = line_of_sight(xy, body.pos, parts, set(target_parts))
        fraction[idx[:, 0], idx[:, 1]] = np.where(visible, est, 0.0)
    goal = near & (fraction >= cfg.success_visible_fraction)

    graph = nav.lattice_graph(free, g)
    to_goal = nav.distance_field(free, goal, g, graph)
    labels = nav.component_labels(free, g, graph)
    # Start outside success range, so no episode is solved at reset.
    start = np.isfinite(to_goal) & (floor_dist > cfg.success_distance_m)
    return NavGrid((0.0, 0.0), g, free, goal, fraction, to_goal, labels, start)


def _candidate(seed: int, attempt: int, cfg: LayoutConfig) -> Layout | None:
    rng = np.random.default_rng(np.random.SeedSequence([seed, attempt]))
    builder = _KitchenBuilder(rng, cfg)
    if not builder.build():
        return None
    parts = tuple(builder.parts)
    target_parts = tuple(builder.target_parts)
    centre, half, yaw = _target_box(parts, target_parts)
    grid = navigation_grid(parts, builder.polygon, builder.size, target_parts, centre, cfg)
    if not grid.start.any():
        return None
    return Layout(
        seed=seed,
        attempt=attempt,
        config=cfg,
        plan=builder.plan_kind,
        size_m=builder.size,
        polygon=builder.polygon,
        parts=parts,
        target_parts=target_parts,
        target_centre=centre,
        target_half=half,
        target_yaw=yaw,
        nav=grid,
    )


def generate_layout(seed: int, config: LayoutConfig) -> Layout:
    """The layout for ``seed``: the first solvable candidate in attempt order."""
    for attempt in range(MAX_ATTEMPTS):
        layout = _candidate(seed, attempt, config)
        if layout is not None:
            return layout
    raise RuntimeError(
        f"no solvable kitchen for layout_seed={seed} in {MAX_ATTEMPTS} attempts with {config}; "
        "the success criteria (success_distance_m, success_visible_fraction, fov_deg) may be "
        "unreachable for this target"
    )
