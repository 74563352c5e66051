"""A privileged shortest-path searcher for KitchenSearch: the ceiling of an eval table.

It reads the layout's navigation grid and target position (state a learner never sees),
walks the geodesic shortest path to the nearest success cell, then turns and pitches to
face the target. Success cells come from an analytic estimate of the target's coverage
(``layout.navigation_grid``), so a cell can disappoint; the oracle then tries the next
best views from that cell and, when they all fail, the next nearest success cell.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import grid as nav
from .env import MOVE_OFFSETS, KitchenSearchEnv
from .layout import CAMERA_HEIGHT_M, PITCH_LIMIT_DEG, PITCH_STEP_DEG

# Views (heading, pitch) tried at one success cell before it counts as a dead end.
VIEWS_PER_CELL = 6


class GreedyOracle:
    """Acts for one KitchenSearchEnv from its public state; call :meth:`act` every step.

    ``act(info)`` takes the info of the current step (or reset) and returns an action
    index into ``env.action_names``. A new episode is recognised by ``info["steps"]``
    going back to 0, so one oracle serves an env for any number of episodes.
    """

    def __init__(self, env: Any, views_per_cell: int = VIEWS_PER_CELL) -> None:
        self.env: KitchenSearchEnv = env.unwrapped
        self.views_per_cell = int(views_per_cell)
        self._index = {name: k for k, name in enumerate(self.env.action_names)}
        # heading offset of each move this action set has -> the move's name
        self._moves = {off: name for name, off in MOVE_OFFSETS.items() if name in self._index}
        self._last_steps = -1
        self._reset_episode()

    def _reset_episode(self) -> None:
        self._layout = None
        self._dead_ends: set[tuple[int, int]] = set()
        self._tried: dict[tuple[int, int], set[tuple[int, float]]] = {}
        self._to_goal_m: np.ndarray | None = None

    # ---- the policy
    def act(self, info: dict) -> int:
        env = self.env
        if info["steps"] <= self._last_steps or env.layout is not self._layout:
            self._reset_episode()
            self._layout = env.layout
        self._last_steps = int(info["steps"])
        cell = (int(info["cell"][0]), int(info["cell"][1]))
        heading = int(round(info["yaw_deg"] / 45.0)) % 8
        pitch = float(info["pitch_deg"])
        if env.stop_action and self._condition(info):
            return self._index["stop"]
        if self._is_goal(cell):
            tried = self._tried.setdefault(cell, set())
            tried.add((heading, pitch))  # this view did not succeed (else the episode ended)
            todo = [v for v in self.views(cell) if v not in tried]
            if todo:
                return self._turn_to(heading, pitch, *todo[0])
            self._dead_ends.add(cell)
            self._to_goal_m = None
        return self._walk(cell, heading)

    def views(self, cell: tuple[int, int]) -> list[tuple[int, float]]:
        """The ``views_per_cell`` (heading, pitch) views from ``cell`` whose optical axis is
        closest to the direction of the target's centre, best first."""
        x, y = self.env.layout.nav.cell_centre(cell)
        tx, ty, tz = self.env.layout.target_centre
        to_target = np.array([tx - x, ty - y, tz - CAMERA_HEIGHT_M])
        to_target /= max(float(np.linalg.norm(to_target)), 1e-9)
        n = int(PITCH_LIMIT_DEG // PITCH_STEP_DEG)
        scored = []
        for h in range(8):
            yaw = math.radians(45.0 * h)
            for k in range(-n, n + 1):
                p = math.radians(k * PITCH_STEP_DEG)
                fwd = (math.cos(p) * math.cos(yaw), math.cos(p) * math.sin(yaw), math.sin(p))
                scored.append((-float(np.dot(fwd, to_target)), h, k * PITCH_STEP_DEG))
        scored.sort()
        return [(h, p) for _, h, p in scored[: self.views_per_cell]]

    # ---- helpers
    def _condition(self, info: dict) -> bool:
        env = self.env
        return (
            info["visible_fraction"] >= env.success_visible_fraction
            and info["distance_m"] <= env.success_distance_m
        )

    def _is_goal(self, cell: tuple[int, int]) -> bool:
        return bool(self.env.goal_cells()[cell]) and cell not in self._dead_ends

    def _distances(self) -> np.ndarray:
        """Geodesic metres to the nearest success cell that is not a dead end."""
        grid = self.env.layout.nav
        if not self._dead_ends:
            return grid.to_goal_m
        if self._to_goal_m is None:
            goals = grid.goal.copy()
            for c in self._dead_ends:
                goals[c] = False
            self._to_goal_m = nav.distance_field(grid.free, goals, grid.grid_m)
        return self._to_goal_m

    def _turn_to(self, heading: int, pitch: float, want_h: int, want_p: float) -> int:
        if heading != want_h:
            left = (want_h - heading) % 8 <= 4
            return self._index["rotate_left" if left else "rotate_right"]
        return self._index["look_up" if want_p > pitch else "look_down"]

    def _walk(self, cell: tuple[int, int], heading: int) -> int:
        """One step along a shortest path: a move if one points down it, else a turn."""
        grid = self.env.layout.nav
        dist = self._distances()
        if not math.isfinite(float(dist[cell])):  # nothing left to reach: look around
            return self._index["rotate_left"]
        options = []
        for k, step in enumerate(nav.DIRECTIONS):
            if nav.step_allowed(grid.free, cell, step):
                cost = grid.grid_m * (math.sqrt(2.0) if step[0] and step[1] else 1.0)
                options.append((cost + float(dist[cell[0] + step[0], cell[1] + step[1]]), k))
        best = min(total for total, _ in options)
        downhill = [k for total, k in options if total <= best + 1e-6]
        for k in downhill:
            move = self._moves.get((k - heading) % 8)
            if move is not None:
                return self._index[move]
        # No move points down the path: turn (the shorter way) until one does.
        turns = [
            (min((k - off - heading) % 8, (heading - k + off) % 8), (k - off) % 8)
            for k in downhill
            for off in self._moves
        ]
        _, want = min(turns)
        return self._turn_to(heading, 0.0, want, 0.0)
