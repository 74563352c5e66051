"""KitchenSearch: find a target object from an egocentric camera in procedural kitchens.

The agent is a kinematic camera at 1.5 m on a floor lattice of ``grid_m`` cells,
facing one of 8 headings (multiples of 45 deg, 0 = +x, counter-clockwise positive)
with a pitch in 30 deg steps clamped to +-60 deg. A move goes one lattice cell along
the current heading (or opposite / sideways for back / strafe); at a diagonal heading
it goes one cell in x and one in y (sqrt(2) * grid_m), so the agent always stands on a
cell centre. A move into a blocked cell (the grid is inflated by the 0.2 m agent
radius) or across a blocked corner leaves the agent in place and counts as a collision.

Success: the target covers at least ``success_visible_fraction`` of the frame and its
centre is within ``success_distance_m`` on the floor plane. Without a STOP action it is
checked every step; with ``stop_action=True`` only the STOP action can succeed, and STOP
always ends the episode (ObjectNav protocol).
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections import OrderedDict
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import grid as nav
from .layout import (
    BACKGROUNDS,
    COMPLEXITIES,
    PITCH_LIMIT_DEG,
    PITCH_STEP_DEG,
    SPLITS,
    TARGETS,
    Layout,
    LayoutConfig,
    generate_layout,
    seed_range,
)
from .rewards import GazeSearchReward, StepState

if TYPE_CHECKING:
    from .render import KitchenRenderer

# Direction of each move relative to the heading, in 45-degree steps (left = +90 deg).
MOVE_OFFSETS = {"move_ahead": 0, "move_left": 2, "move_back": 4, "move_right": 6}
# Action sets. "seed7" is the seed project's 7-action set: no move_back, order as listed.
ACTION_SETS: dict[str, tuple[str, ...]] = {
    "full": (
        "move_ahead",
        "move_back",
        "move_left",
        "move_right",
        "rotate_left",
        "rotate_right",
        "look_up",
        "look_down",
    ),
    "seed7": (
        "move_ahead",
        "rotate_left",
        "rotate_right",
        "look_up",
        "look_down",
        "move_left",
        "move_right",
    ),
}
RENDER_MODES = (None, "rgb_array")
_LAYOUT_CACHE_SIZE = 32

_DEFAULTS: dict[str, Any] = {
    "resolution": 84,
    "width": None,
    "height": None,
    "fov_deg": 90.0,
    "complexity": "simple",
    "target": "microwave",
    "obstacles": False,
    "background": "plain",
    "actions": "full",
    "stop_action": False,
    "grid_m": 0.25,
    "max_steps": 200,
    "done_on_success": True,
    "split": "train",
    "layout_seed": None,
    "success_distance_m": 1.5,
    "success_visible_fraction": 0.05,
    "start_max_geodesic_m": None,
    "curriculum_start_m": None,
    "curriculum_steps": 0,
    "reward": None,
    "render_mode": None,
}


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(
        v, (bool, np.bool_)
    )


def _one_of(name: str, value: Any, allowed: tuple) -> None:
    if value not in allowed:
        raise ValueError(f"env.{name}={value!r}: must be one of {', '.join(map(str, allowed))}")


def frame_size(resolution: int, width: int | None, height: int | None) -> tuple[int, int]:
    """(width, height) of the frames: `env.width`/`env.height` where set (wide frames, e.g.
    Peek-a-bot's 1024x128 for detectors), `env.resolution` (the square shorthand) otherwise."""
    return int(width or resolution), int(height or resolution)


def validate_kitchen_args(**kwargs: Any) -> dict[str, Any]:
    """Check KitchenSearch constructor arguments; return them completed with defaults.

    Raises ValueError with a one-line message naming the field as ``env.<name>``.
    """
    unknown = sorted(set(kwargs) - set(_DEFAULTS))
    if unknown:
        raise ValueError(f"env.{unknown[0]}: unknown key; valid keys are {', '.join(_DEFAULTS)}")
    a = {**_DEFAULTS, **kwargs}
    r = a["resolution"]
    if not _is_int(r) or r <= 0:
        raise ValueError(f"env.resolution={r!r}: must be a positive integer")
    if r > 2048:
        raise ValueError(f"env.resolution={r!r}: must be at most 2048")
    for name in ("width", "height"):  # null = env.resolution (square frames)
        v = a[name]
        if v is not None and (not _is_int(v) or not 0 < v <= 2048):
            raise ValueError(
                f"env.{name}={v!r}: must be null (= env.resolution) or an integer in [1, 2048]"
            )
    fov = a["fov_deg"]
    if not _is_real(fov) or not 0.0 < float(fov) < 180.0:
        raise ValueError(f"env.fov_deg={fov!r}: must be in (0, 180)")
    _one_of("complexity", a["complexity"], COMPLEXITIES)
    _one_of("target", a["target"], TARGETS)
    _one_of("background", a["background"], BACKGROUNDS)
    _one_of("actions", a["actions"], tuple(ACTION_SETS))
    _one_of("split", a["split"], SPLITS)
    for name in ("obstacles", "stop_action", "done_on_success"):
        if not isinstance(a[name], (bool, np.bool_)):
            raise ValueError(f"env.{name}={a[name]!r}: must be true or false")
    g = a["grid_m"]
    if not _is_real(g) or not 0.05 <= float(g) <= 1.0:
        raise ValueError(f"env.grid_m={g!r}: must be in [0.05, 1.0] metres")
    ms = a["max_steps"]
    if not _is_int(ms) or ms <= 0:
        raise ValueError(f"env.max_steps={ms!r}: must be a positive integer")
    ls = a["layout_seed"]
    if ls is not None:
        lo, hi = seed_range(a["split"])
        if not _is_int(ls) or not lo <= ls < hi:
            raise ValueError(
                f"env.layout_seed={ls!r}: must be null or an integer in [{lo}, {hi}) for split '{a['split']}'"
            )
    sd = a["success_distance_m"]
    if not _is_real(sd) or not float(sd) > 0.0:
        raise ValueError(f"env.success_distance_m={sd!r}: must be a positive number of metres")
    sv = a["success_visible_fraction"]
    if not _is_real(sv) or not 0.0 < float(sv) <= 1.0:
        raise ValueError(f"env.success_visible_fraction={sv!r}: must be in (0, 1]")
    sg = a["start_max_geodesic_m"]
    if sg is not None and (not _is_real(sg) or float(sg) <= 0.0):
        raise ValueError(
            f"env.start_max_geodesic_m={sg!r}: must be null or a positive number of metres"
        )
    cs = a["curriculum_start_m"]
    if cs is not None and (not _is_real(cs) or float(cs) <= 0.0):
        raise ValueError(
            f"env.curriculum_start_m={cs!r}: must be null or a positive number of metres"
        )
    cn = a["curriculum_steps"]
    if not _is_int(cn) or cn < 0:
        raise ValueError(f"env.curriculum_steps={cn!r}: must be a non-negative integer")
    rw = a["reward"]
    if rw is not None and not callable(rw):
        raise ValueError(
            f"env.reward={rw!r}: must be null or a callable reward(prev, cur) -> float"
        )
    _one_of("render_mode", a["render_mode"], RENDER_MODES)
    return a


class KitchenSearchEnv(gym.Env):
    """Gymnasium env; observation = the RGB frame, Box(0, 255, (H, W, 3), uint8).

    info (reset and step): success, distance_m, visible_fraction, collided, position
    (float32 [x, y]), cell ((i, j) lattice index), yaw_deg, pitch_deg, steps,
    target_mask (H x W bool), layout_seed, geodesic_m (8-connected grid distance to the
    nearest success cell). reset adds shortest_path_m (= geodesic_m at the start) and
    reachable_cells (number of cells reachable from the start).

    Success cells are those within success_distance_m of the target with a clear line
    of sight to it where an analytic estimate of the target's frame coverage, facing it
    at the best heading and pitch, reaches success_visible_fraction
    (``layout.estimated_visible_fraction``; it errs on the conservative side).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}

    def __init__(
        self,
        resolution: int = 84,
        width: int | None = None,
        height: int | None = None,
        fov_deg: float = 90.0,
        complexity: str = "simple",
        target: str = "microwave",
        obstacles: bool = False,
        background: str = "plain",
        actions: str = "full",
        stop_action: bool = False,
        grid_m: float = 0.25,
        max_steps: int = 200,
        done_on_success: bool = True,
        split: str = "train",
        layout_seed: int | None = None,
        success_distance_m: float = 1.5,
        success_visible_fraction: float = 0.05,
        start_max_geodesic_m: float | None = None,
        curriculum_start_m: float | None = None,
        curriculum_steps: int = 0,
        reward: Callable[[StepState, StepState], float] | None = None,
        render_mode: str | None = None,
    ) -> None:
        a = validate_kitchen_args(
            resolution=resolution,
            width=width,
            height=height,
            fov_deg=fov_deg,
            complexity=complexity,
            target=target,
            obstacles=obstacles,
            background=background,
            actions=actions,
            stop_action=stop_action,
            grid_m=grid_m,
            max_steps=max_steps,
            done_on_success=done_on_success,
            split=split,
            layout_seed=layout_seed,
            success_distance_m=success_distance_m,
            success_visible_fraction=success_visible_fraction,
            start_max_geodesic_m=start_max_geodesic_m,
            curriculum_start_m=curriculum_start_m,
            curriculum_steps=curriculum_steps,
            reward=reward,
            render_mode=render_mode,
        )
        self.resolution = int(a["resolution"])
        self.width, self.height = frame_size(a["resolution"], a["width"], a["height"])
        self.fov_deg = float(a["fov_deg"])
        self.stop_action = bool(a["stop_action"])
        self.max_steps = int(a["max_steps"])
        self.done_on_success = bool(a["done_on_success"])
        self.split = a["split"]
        self.layout_seed = None if a["layout_seed"] is None else int(a["layout_seed"])
        self.success_distance_m = float(a["success_distance_m"])
        self.success_visible_fraction = float(a["success_visible_fraction"])
        self.render_mode = a["render_mode"]
        sg = a["start_max_geodesic_m"]
        self.start_max_geodesic_m = None if sg is None else float(sg)
        cs = a["curriculum_start_m"]
        self.curriculum_start_m = None if cs is None else float(cs)
        self.curriculum_steps = int(a["curriculum_steps"])
        self._total_steps = 0  # steps over this env's life: the curriculum's clock
        self.reward_fn = a["reward"] if a["reward"] is not None else GazeSearchReward()
        self.layout_config = LayoutConfig(
            complexity=a["complexity"],
            target=a["target"],
            obstacles=bool(a["obstacles"]),
            background=a["background"],
            grid_m=float(a["grid_m"]),
            success_distance_m=self.success_distance_m,
            success_visible_fraction=self.success_visible_fraction,
            fov_deg=self.fov_deg,
        )
        self.action_names: tuple[str, ...] = ACTION_SETS[a["actions"]] + (
            ("stop",) if self.stop_action else ()
        )
        self.action_space = spaces.Discrete(len(self.action_names))
        h, w = self.height, self.width
        self.observation_space = spaces.Box(0, 255, (h, w, 3), np.uint8)

        self._renderer = None
        self._layouts: OrderedDict[int, Layout] = OrderedDict()
        self.layout: Layout | None = None
        self._reachable: np.ndarray | None = None
        self._cell = (0, 0)
        self.start_cell: tuple[int, int] | None = None
        self._heading = 0
        self._pitch = 0.0
        self._steps = 0
        self._last_blocked: int | None = None
        self._prev: StepState | None = None
        self._last_obs = np.zeros((h, w, 3), dtype=np.uint8)

    # ---- public helpers
    @property
    def renderer(self) -> KitchenRenderer:
        """The env's one KitchenRenderer (created on first use, reused for every layout)."""
        if self._renderer is None:
            from .render import KitchenRenderer

            self._renderer = KitchenRenderer(
                self.resolution, self.fov_deg, width=self.width, height=self.height
            )
        return self._renderer

    @property
    def cell(self) -> tuple[int, int]:
        return self._cell

    @property
    def yaw_deg(self) -> float:
        return 45.0 * self._heading

    @property
    def pitch_deg(self) -> float:
        return self._pitch

    @property
    def position(self) -> np.ndarray:
        return np.asarray(self.layout.nav.cell_centre(self._cell), dtype=np.float32)

    def layout_for(self, layout_seed: int) -> Layout:
        """The layout for a seed under this env's config (small LRU cache)."""
        layout = self._layouts.get(layout_seed)
        if layout is None:
            layout = generate_layout(layout_seed, self.layout_config)
            self._layouts[layout_seed] = layout
            if len(self._layouts) > _LAYOUT_CACHE_SIZE:
                self._layouts.popitem(last=False)
        else:
            self._layouts.move_to_end(layout_seed)
        return layout

    def reachable_cells(self) -> np.ndarray:
        """Boolean (nx, ny) mask of the free cells reachable from this episode's start;
        ``.sum()`` is the denominator of exploration coverage."""
        return self._reachable

    def goal_cells(self) -> np.ndarray:
        """Boolean mask of cells from which success is possible (analytic estimate)."""
        return self.layout.nav.goal

    # ---- gymnasium API
    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        options = options or {}
        layout_seed = options.get("layout_seed", self.layout_seed)
        if layout_seed is None:
            lo, hi = seed_range(self.split)
            layout_seed = int(self.np_random.integers(lo, hi))
        else:
            validate_kitchen_args(split=self.split, layout_seed=layout_seed)
        self._load(self.layout_for(int(layout_seed)))
        nav_grid = self.layout.nav
        admissible = nav_grid.start
        limit = self.start_limit_m(nav_grid.to_goal_m[admissible])
        if limit is not None:
            # Easy-task or curriculum starts: within this geodesic distance of a success cell.
            near = admissible & (nav_grid.to_goal_m <= limit)
            admissible = near if near.any() else admissible
        starts = np.argwhere(admissible)
        start = starts[int(self.np_random.integers(len(starts)))]
        self._cell = (int(start[0]), int(start[1]))
        self.start_cell = self._cell
        self._heading = int(self.np_random.integers(8))
        self._pitch = 0.0
        self._steps = 0
        self._last_blocked = None
        labels = self.layout.nav.labels
        self._reachable = labels == labels[self._cell]
        if hasattr(self.reward_fn, "reset"):
            self.reward_fn.reset()
        obs, info, state = self._observe(collided=False, repeated=False, stopped=False)
        self._prev = state
        info["shortest_path_m"] = info["geodesic_m"]
        info["reachable_cells"] = int(self._reachable.sum())
        return obs, info

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = int(action)
        if not 0 <= a < len(self.action_names):
            raise ValueError(f"action {action!r} outside Discrete({len(self.action_names)})")
        name = self.action_names[a]
        collided = stopped = False
        offset = MOVE_OFFSETS.get(name)
        if offset is not None:
            step = nav.DIRECTIONS[(self._heading + offset) % 8]
            if nav.step_allowed(self.layout.nav.free, self._cell, step):
                self._cell = (self._cell[0] + step[0], self._cell[1] + step[1])
            else:
                collided = True
        elif name == "rotate_left":
            self._heading = (self._heading + 1) % 8
        elif name == "rotate_right":
            self._heading = (self._heading - 1) % 8
        elif name == "look_up":
            self._pitch = min(self._pitch + PITCH_STEP_DEG, PITCH_LIMIT_DEG)
        elif name == "look_down":
            self._pitch = max(self._pitch - PITCH_STEP_DEG, -PITCH_LIMIT_DEG)
        else:
            stopped = True
        repeated = collided and self._last_blocked == a
        self._last_blocked = a if collided else None
        self._steps += 1
        self._total_steps += 1
        obs, info, state = self._observe(collided=collided, repeated=repeated, stopped=stopped)
        if self.stop_action:
            terminated = stopped
        else:
            terminated = state.success and self.done_on_success
        truncated = not terminated and self._steps >= self.max_steps
        reward = float(self.reward_fn(self._prev, state))
        self._prev = state
        return obs, reward, terminated, truncated, info

    def render(self) -> np.ndarray | None:
        if self.render_mode == "rgb_array":
            return self._last_obs.copy()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.layout = None

    def start_limit_m(self, start_geodesic_m: np.ndarray) -> float | None:
        """The largest start-to-goal geodesic distance allowed at this reset (None: any).

        The curriculum grows it linearly with this env's step count, from curriculum_start_m
        to the farthest admissible start of the layout (``start_geodesic_m``), over
        curriculum_steps; after that, and whenever it is off, only start_max_geodesic_m limits.
        """
        limit = self.start_max_geodesic_m
        if self.curriculum_start_m is not None and self._total_steps < self.curriculum_steps:
            finite = start_geodesic_m[np.isfinite(start_geodesic_m)]
            far = float(finite.max()) if finite.size else self.curriculum_start_m
            t = self._total_steps / self.curriculum_steps
            grown = self.curriculum_start_m + t * max(0.0, far - self.curriculum_start_m)
            limit = grown if limit is None else min(limit, grown)
        return limit

    # ---- poses, state
    def set_pose(
        self, cell: tuple[int, int], heading: int, pitch_deg: float = 0.0
    ) -> tuple[np.ndarray, dict]:
        """Put the agent at a free ``cell`` with heading index 0-7 and pitch; re-render.

        For tests, previews and scripted probes; the step counter is unchanged.
        """
        if self.layout is None:
            raise RuntimeError("call reset() before set_pose()")
        cell = (int(cell[0]), int(cell[1]))
        if not self.layout.nav.free[cell]:
            raise ValueError(f"cell {cell} is not free")
        if abs(pitch_deg) > PITCH_LIMIT_DEG:
            raise ValueError(f"pitch_deg={pitch_deg}: must be within +-{PITCH_LIMIT_DEG}")
        self._cell, self._heading, self._pitch = cell, int(heading) % 8, float(pitch_deg)
        obs, info, state = self._observe(collided=False, repeated=False, stopped=False)
        self._prev = state
        return obs, info

    def get_state(self) -> dict:
        """Everything needed to continue this episode exactly (for resumable runs)."""
        return {
            "layout_seed": None if self.layout is None else self.layout.seed,
            "cell": self._cell,
            "heading": self._heading,
            "pitch": self._pitch,
            "steps": self._steps,
            "total_steps": self._total_steps,
            "last_blocked": self._last_blocked,
            "prev": None if self._prev is None else dataclasses.asdict(self._prev),
            "np_random": copy.deepcopy(self.np_random.bit_generator.state),
            "reward": copy.deepcopy(getattr(self.reward_fn, "__dict__", None)),
            "last_obs": self._last_obs.copy(),
        }

    def set_state(self, state: dict) -> None:
        """Restore a :meth:`get_state` snapshot (same env config)."""
        if state["layout_seed"] is not None:
            self._load(self.layout_for(int(state["layout_seed"])))
        self._cell = tuple(state["cell"])
        self._heading, self._pitch = int(state["heading"]), float(state["pitch"])
        self._steps, self._last_blocked = int(state["steps"]), state["last_blocked"]
        self._total_steps = int(state.get("total_steps", 0))
        self._prev = None if state["prev"] is None else StepState(**state["prev"])
        self.np_random.bit_generator.state = copy.deepcopy(state["np_random"])
        if state["reward"] is not None:
            self.reward_fn.__dict__.update(copy.deepcopy(state["reward"]))
        self._last_obs = state["last_obs"].copy()
        if self.layout is not None:
            labels = self.layout.nav.labels
            self._reachable = labels == labels[self._cell]

    # ---- internals
    def _load(self, layout: Layout) -> None:
        self.layout = layout
        self.renderer.load(layout)
        self._target_xy = (layout.target_centre[0], layout.target_centre[1])

    def _observe(
        self, collided: bool, repeated: bool, stopped: bool
    ) -> tuple[np.ndarray, dict, StepState]:
        lay = self.layout
        x, y = lay.nav.cell_centre(self._cell)
        yaw = 45.0 * self._heading
        renderer = self._renderer
        renderer.set_camera(x, y, yaw, self._pitch)
        rgb, mask = renderer.render_rgb_and_mask()
        visible = float(np.count_nonzero(mask)) / mask.size
        distance = math.hypot(x - self._target_xy[0], y - self._target_xy[1])
        condition = visible >= self.success_visible_fraction and distance <= self.success_distance_m
        success = condition and (stopped or not self.stop_action)
        state = StepState(
            success=success,
            distance_m=distance,
            visible_fraction=visible,
            collided=collided,
            repeated_blocked=repeated,
            steps=self._steps,
            max_steps=self.max_steps,
            success_distance_m=self.success_distance_m,
            success_visible_fraction=self.success_visible_fraction,
            stopped=stopped,
            geodesic_m=float(lay.nav.to_goal_m[self._cell]),
        )
        info = {
            "success": success,
            "distance_m": distance,
            "visible_fraction": visible,
            "collided": collided,
            "position": np.array((x, y), dtype=np.float32),
            "cell": self._cell,
            "yaw_deg": yaw,
            "pitch_deg": self._pitch,
            "steps": self._steps,
            "target_mask": mask,
            "layout_seed": lay.seed,
            "geodesic_m": state.geodesic_m,
        }
        self._last_obs = rgb
        return rgb, info, state
