"""Occupancy lattice and geodesic distances for KitchenSearch.

A grid is a boolean array ``free[i, j]``: cell i along x, cell j along y, True where
the agent's centre may stand. The agent moves between the 8 neighbours of a cell;
a diagonal step is only allowed when both orthogonal cells beside it are free too,
so it never cuts a blocked corner. That rule is shared by the env's motion and by
every distance computed here.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from .geometry import points_in_polygon

# The 8 lattice directions in heading order: heading k points at 45*k degrees.
DIRECTIONS: tuple[tuple[int, int], ...] = (
    (1, 0),
    (1, 1),
    (0, 1),
    (-1, 1),
    (-1, 0),
    (-1, -1),
    (0, -1),
    (1, -1),
)


def step_allowed(free: np.ndarray, cell: tuple[int, int], step: tuple[int, int]) -> bool:
    """Whether one lattice move from ``cell`` by ``step`` stays on free cells."""
    nx, ny = free.shape
    i, j = cell[0] + step[0], cell[1] + step[1]
    if not (0 <= i < nx and 0 <= j < ny) or not free[i, j]:
        return False
    if step[0] != 0 and step[1] != 0:
        return bool(free[cell[0] + step[0], cell[1]] and free[cell[0], cell[1] + step[1]])
    return True


def lattice_graph(free: np.ndarray, grid_m: float) -> csr_matrix:
    """Sparse undirected graph of the free cells; edge weights in metres.

    Node index is ``i * ny + j``. Orthogonal edges cost ``grid_m``, diagonal ones
    ``sqrt(2) * grid_m`` and exist only without corner cutting.
    """
    free = np.asarray(free, dtype=bool)
    nx, ny = free.shape
    index = np.arange(nx * ny).reshape(nx, ny)

    def window(arr: np.ndarray, di: int, dj: int, oi: int, oj: int) -> np.ndarray:
        # arr[i + oi, j + oj] for every cell (i, j) whose (di, dj) neighbour is in bounds.
        i0, j0 = max(0, -di), max(0, -dj)
        return arr[i0 + oi : nx - max(0, di) + oi, j0 + oj : ny - max(0, dj) + oj]

    rows, cols, weights = [], [], []
    # Only 4 of the 8 offsets; dijkstra(directed=False) makes the edges two-way.
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        ok = window(free, di, dj, 0, 0) & window(free, di, dj, di, dj)
        diagonal = di != 0 and dj != 0
        if diagonal:
            # Both orthogonal side cells must be free as well (no corner cutting).
            ok &= window(free, di, dj, di, 0) & window(free, di, dj, 0, dj)
        rows.append(window(index, di, dj, 0, 0)[ok])
        cols.append(window(index, di, dj, di, dj)[ok])
        weights.append(np.full(int(ok.sum()), grid_m * (math.sqrt(2.0) if diagonal else 1.0)))
    n = nx * ny
    graph = coo_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    return graph.tocsr()


def _cell_indices(
    cells: np.ndarray | Iterable[tuple[int, int]], shape: tuple[int, int]
) -> np.ndarray:
    """Flat node indices of a boolean cell mask or of a list of (i, j) cells."""
    arr = np.asarray(cells if isinstance(cells, np.ndarray) else list(cells))
    if arr.dtype == bool:
        if arr.shape != shape:
            raise ValueError(f"cell mask has shape {arr.shape}, grid has {shape}")
        return np.flatnonzero(arr)
    arr = arr.reshape(-1, 2).astype(np.int64)
    return arr[:, 0] * shape[1] + arr[:, 1]


def distance_field(
    free: np.ndarray,
    sources: np.ndarray | Iterable[tuple[int, int]],
    grid_m: float,
    graph: csr_matrix | None = None,
) -> np.ndarray:
    """Geodesic distance (metres) from every cell to the nearest source cell.

    ``sources`` is a boolean mask shaped like ``free`` or a list of (i, j) cells.
    Unreachable and blocked cells hold ``inf``.
    """
    free = np.asarray(free, dtype=bool)
    idx = _cell_indices(sources, free.shape)
    idx = idx[free.ravel()[idx]]
    if len(idx) == 0:
        return np.full(free.shape, np.inf)
    if graph is None:
        graph = lattice_graph(free, grid_m)
    dist = dijkstra(graph, directed=False, indices=idx, min_only=True)
    dist = np.where(free.ravel(), dist, np.inf)
    return dist.reshape(free.shape)


def geodesic_distance(
    free: np.ndarray,
    start: tuple[int, int],
    goals: np.ndarray | Iterable[tuple[int, int]],
    grid_m: float,
) -> float:
    """Shortest 8-connected path length (metres) from ``start`` to the nearest goal cell.

    Returns ``inf`` when no goal is reachable or the start is blocked.
    """
    free = np.asarray(free, dtype=bool)
    if not free[start]:
        return math.inf
    goal_idx = _cell_indices(goals, free.shape)
    if len(goal_idx) == 0:
        return math.inf
    start_idx = start[0] * free.shape[1] + start[1]
    dist = dijkstra(lattice_graph(free, grid_m), directed=False, indices=start_idx)
    return float(np.min(dist[goal_idx]))


def component_labels(
    free: np.ndarray, grid_m: float, graph: csr_matrix | None = None
) -> np.ndarray:
    """Connected-component label of every cell under the lattice motion rule (-1 if blocked)."""
    free = np.asarray(free, dtype=bool)
    if graph is None:
        graph = lattice_graph(free, grid_m)
    _, labels = connected_components(graph, directed=False)
    return np.where(free.ravel(), labels, -1).reshape(free.shape)


def cell_centres(origin: tuple[float, float], shape: tuple[int, int], grid_m: float) -> np.ndarray:
    """World (x, y) of every cell centre, shape (nx, ny, 2)."""
    xs = origin[0] + (np.arange(shape[0]) + 0.5) * grid_m
    ys = origin[1] + (np.arange(shape[1]) + 0.5) * grid_m
    return np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1)


def occupancy_grid(
    polygon: np.ndarray,
    rects: np.ndarray,
    circles: np.ndarray,
    origin: tuple[float, float],
    shape: tuple[int, int],
    grid_m: float,
    agent_radius_m: float,
) -> np.ndarray:
    """Free cells of a floor plan: inside ``polygon`` and at least the agent radius
    away from every blocking footprint.

    ``rects`` is (K, 5) of (cx, cy, hx, hy, yaw); ``circles`` is (L, 3) of (cx, cy, r).
    Obstacles are inflated by ``agent_radius_m`` so the grid holds the agent's centre.
    """
    centres = cell_centres(origin, shape, grid_m).reshape(-1, 2)
    free = points_in_polygon(centres, polygon)
    if len(rects):
        rel = centres[:, None, :] - rects[None, :, :2]
        c, s = np.cos(rects[:, 4]), np.sin(rects[:, 4])
        lx = rel[..., 0] * c + rel[..., 1] * s
        ly = -rel[..., 0] * s + rel[..., 1] * c
        ox = np.maximum(np.abs(lx) - rects[:, 2], 0.0)
        oy = np.maximum(np.abs(ly) - rects[:, 3], 0.0)
        free &= np.all(ox * ox + oy * oy >= agent_radius_m**2, axis=1)
    if len(circles):
        rel = centres[:, None, :] - circles[None, :, :2]
        dist = np.sqrt(np.sum(rel * rel, axis=-1)) - circles[:, 2]
        free &= np.all(dist >= agent_radius_m, axis=1)
    return free.reshape(shape)
