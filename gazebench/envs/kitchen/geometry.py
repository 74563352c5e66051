"""Small rigid-body geometry helpers shared by the layout generator and the renderer.

Pure numpy. Quaternions are MuJoCo's (w, x, y, z); rotation matrices map a
part's local frame to the world frame (columns are the local axes).
"""

from __future__ import annotations

import math

import numpy as np

Quat = tuple[float, float, float, float]

IDENTITY_QUAT: Quat = (1.0, 0.0, 0.0, 0.0)


def axis_angle_quat(axis: tuple[float, float, float], angle_rad: float) -> Quat:
    """Quaternion of a rotation by ``angle_rad`` about a unit ``axis``."""
    s = math.sin(angle_rad / 2.0)
    return (math.cos(angle_rad / 2.0), axis[0] * s, axis[1] * s, axis[2] * s)


def yaw_quat(yaw_rad: float) -> Quat:
    """Rotation about the world z axis."""
    return axis_angle_quat((0.0, 0.0, 1.0), yaw_rad)


def quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quats_to_mats(quats: np.ndarray) -> np.ndarray:
    """3x3 rotation matrices (K x 3 x 3) of K (not necessarily normalised) quaternions (K x 4),
    in one vectorised pass (a layout's line-of-sight test takes hundreds of parts at once)."""
    q = np.asarray(quats, dtype=np.float64).reshape(-1, 4)
    w, x, y, z = (q / np.linalg.norm(q, axis=1, keepdims=True)).T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


def quat_to_mat(q: Quat) -> np.ndarray:
    """3x3 rotation matrix of a (not necessarily normalised) quaternion."""
    return quats_to_mats([q])[0]


def quat_yaw(q: Quat) -> float:
    """Yaw angle of a rotation that is purely about z."""
    return 2.0 * math.atan2(q[3], q[0])


def bounding_half_extents(shape: str, size: tuple[float, float, float]) -> np.ndarray:
    """Half extents, in the part's own frame, of the box enclosing a MuJoCo primitive."""
    if shape == "box" or shape == "ellipsoid":
        return np.array(size, dtype=np.float64)
    if shape == "cylinder":
        return np.array([size[0], size[0], size[1]], dtype=np.float64)
    if shape == "capsule":
        return np.array([size[0], size[0], size[1] + size[0]], dtype=np.float64)
    raise ValueError(f"unknown shape {shape!r}")


def points_inside(
    local: np.ndarray, shape: str, size: tuple[float, float, float], tol: float
) -> np.ndarray:
    """Which points (N x 3, in the part frame) lie within ``tol`` of a primitive's volume."""
    if shape == "box":
        return np.all(np.abs(local) <= np.asarray(size) + tol, axis=-1)
    if shape == "cylinder":
        r = size[0] + tol
        radial = local[:, 0] ** 2 + local[:, 1] ** 2 <= r * r
        return radial & (np.abs(local[:, 2]) <= size[1] + tol)
    if shape == "capsule":
        z = np.clip(local[:, 2], -size[1], size[1])
        r = size[0] + tol
        return local[:, 0] ** 2 + local[:, 1] ** 2 + (local[:, 2] - z) ** 2 <= r * r
    if shape == "ellipsoid":
        # Inflate each semi-axis by tol: exact enough for the mm-scale tolerance used.
        semi = np.asarray(size) + tol
        return np.sum((local / semi) ** 2, axis=-1) <= 1.0
    raise ValueError(f"unknown shape {shape!r}")


def box_silhouette_area(direction: np.ndarray, rot: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Orthographic silhouette area of a box seen along unit ``direction`` (N x 3).

    For a box the projected area is the sum over its three face pairs of face area
    times |cos| between the face normal and the view direction.
    """
    cos = np.abs(direction @ rot)  # N x 3, cosine against each local axis
    faces = 4.0 * np.array([half[1] * half[2], half[0] * half[2], half[0] * half[1]])
    return cos @ faces


def segments_hit_boxes(
    start: np.ndarray, end: np.ndarray, centres: np.ndarray, rots: np.ndarray, halves: np.ndarray
) -> np.ndarray:
    """Slab test of N segments ``start[i] -> end`` against K oriented boxes: (N, K) bool.

    ``end`` is one point (3,) or one per segment (N, 3); boxes are given by centres
    (K, 3), rotation matrices (K, 3, 3) and half extents (K, 3).
    """
    end = np.broadcast_to(end, start.shape)
    # Segment origin and direction in every box frame: (N, K, 3).
    p0 = np.einsum("nkj,kji->nki", start[:, None, :] - centres[None], rots)
    d = np.einsum("nj,kji->nki", end - start, rots)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-halves - p0) / d
        t2 = (halves - p0) / d
    parallel = np.abs(d) < 1e-12
    # A segment parallel to a slab misses unless it lies inside that slab.
    t_near = np.where(parallel, np.where(np.abs(p0) <= halves, -np.inf, np.inf), np.minimum(t1, t2))
    t_far = np.where(parallel, np.where(np.abs(p0) <= halves, np.inf, -np.inf), np.maximum(t1, t2))
    t_lo = np.maximum(t_near.max(axis=-1), 0.0)
    t_hi = np.minimum(t_far.min(axis=-1), 1.0)
    return t_lo <= t_hi


def rect_corners(cx: float, cy: float, hx: float, hy: float, yaw: float) -> np.ndarray:
    """Corners (4 x 2) of a rectangle with half sizes (hx, hy) rotated by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ np.array([[c, s], [-s, c]]) + np.array([cx, cy])


def rects_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """Separating-axis test for two convex quads given as 4 x 2 corner arrays.

    ``margin`` demands at least that much clearance between them. Plain Python: the
    quads are tiny and this runs thousands of times per layout.
    """
    qa, qb = a.tolist(), b.tolist()
    # Cheap reject on the axis-aligned bounds (most pairs are far apart).
    if (
        max(p[0] for p in qa) + margin <= min(p[0] for p in qb)
        or max(p[0] for p in qb) + margin <= min(p[0] for p in qa)
        or max(p[1] for p in qa) + margin <= min(p[1] for p in qb)
        or max(p[1] for p in qb) + margin <= min(p[1] for p in qa)
    ):
        return False
    for quad in (qa, qb):
        for k in range(4):
            (x0, y0), (x1, y1) = quad[k], quad[(k + 1) % 4]
            ax, ay = y0 - y1, x1 - x0
            norm = math.hypot(ax, ay)
            ax, ay = ax / norm, ay / norm
            pa = [x * ax + y * ay for x, y in qa]
            pb = [x * ax + y * ay for x, y in qb]
            if max(pa) + margin <= min(pb) or max(pb) + margin <= min(pa):
                return False
    return True


def points_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: which of ``points`` (N x 2) lie inside ``polygon`` (M x 2)."""
    if len(points) <= _SMALL_POINTS:
        return np.array([_point_in_polygon(x, y, polygon.tolist()) for x, y in points.tolist()])
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = polygon[:, 0], polygon[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1


# Up to this many points (a rectangle's corners: thousands of calls a layout) the plain-Python
# test is some 10x faster than numpy's per-call overhead, and gives the same answers: the same
# float64 operations in the same order.
_SMALL_POINTS = 8


def _point_in_polygon(x: float, y: float, polygon: list[list[float]]) -> bool:
    inside = False
    for (x0, y0), (x1, y1) in zip(polygon, polygon[1:] + polygon[:1], strict=True):
        if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
            inside = not inside
    return inside
