"""Navigation measures, each defined once and used by both training logs and eval."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def spl(success: bool, shortest_path_m: float, path_length_m: float) -> float:
    """Success weighted by path length, S * l / max(p, l) (Anderson et al. 2018, Eq. 1)."""
    if not success:
        return 0.0
    if shortest_path_m <= 0.0:
        return 1.0
    return float(shortest_path_m / max(path_length_m, shortest_path_m))


def soft_spl(
    start_geodesic_m: float, end_geodesic_m: float, shortest_path_m: float, path_length_m: float
) -> float:
    """Soft-SPL: progress (1 - d_T / d_0) instead of binary success (Datta et al. 2020, §4)."""
    if start_geodesic_m <= 0.0:
        return 1.0
    progress = max(0.0, 1.0 - end_geodesic_m / start_geodesic_m)
    efficiency = (
        1.0 if shortest_path_m <= 0.0 else shortest_path_m / max(path_length_m, shortest_path_m)
    )
    return float(progress * efficiency)


def coverage(visited_cells: int, reachable_cells: int) -> float:
    """Exploration coverage: unique visited cells over the layout's reachable cells."""
    return float(visited_cells) / float(max(reachable_cells, 1))


@dataclass
class EpisodeTracker:
    """Accumulates one episode's measures from the env's per-step info."""

    shortest_path_m: float = 0.0
    start_geodesic_m: float = 0.0
    reachable_cells: int = 1
    ret: float = 0.0
    length: int = 0
    collisions: int = 0
    path_length_m: float = 0.0
    visited: set = field(default_factory=set)
    last_position: np.ndarray | None = None

    def start(self, info: dict) -> None:
        self.shortest_path_m = float(info.get("shortest_path_m", 0.0))
        self.start_geodesic_m = float(info.get("geodesic_m", self.shortest_path_m))
        self.reachable_cells = int(info.get("reachable_cells", 1))
        self.ret, self.length, self.collisions, self.path_length_m = 0.0, 0, 0, 0.0
        self.visited = {tuple(info["cell"])} if "cell" in info else set()
        self.last_position = np.asarray(info.get("position", (0.0, 0.0)), dtype=np.float64)

    def step(self, reward: float, info: dict) -> None:
        self.ret += float(reward)
        self.length += 1
        self.collisions += int(bool(info.get("collided", False)))
        pos = np.asarray(info.get("position", (0.0, 0.0)), dtype=np.float64)
        if self.last_position is not None:
            self.path_length_m += float(np.linalg.norm(pos - self.last_position))
        self.last_position = pos
        if "cell" in info:
            self.visited.add(tuple(info["cell"]))

    def finish(self, info: dict) -> dict[str, float]:
        success = bool(info.get("success", False))
        end_geo = float(info.get("geodesic_m", 0.0 if success else self.start_geodesic_m))
        return {
            "return": self.ret,
            "length": float(self.length),
            "success": float(success),
            "spl": spl(success, self.shortest_path_m, self.path_length_m),
            "soft_spl": soft_spl(
                self.start_geodesic_m, end_geo, self.shortest_path_m, self.path_length_m
            ),
            "collisions": float(self.collisions),
            "coverage": coverage(len(self.visited), self.reachable_cells),
            "path_length_m": self.path_length_m,
        }


EPISODE_KEYS = (
    "return",
    "length",
    "success",
    "spl",
    "soft_spl",
    "collisions",
    "coverage",
    "path_length_m",
)
