"""KitchenSearch: visual search for a target object in procedural MuJoCo kitchens.

Importing this package registers ``gazebench/KitchenSearch-v0`` with Gymnasium, so
``gymnasium.make("gazebench/KitchenSearch-v0", resolution=32)`` works afterwards.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco: it reads it once

from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402

from .env import ACTION_SETS as _ACTION_SET_NAMES  # noqa: E402
from .env import KitchenSearchEnv, validate_kitchen_args  # noqa: E402
from .layout import BACKGROUNDS, COMPLEXITIES, SPLITS, TARGETS, seed_range  # noqa: E402
from .rewards import GazeSearchReward, PeekabotReward, StepState  # noqa: E402
from .speed import env_step_rate, raw_render_rate, speed_report  # noqa: E402

ENV_ID = "gazebench/KitchenSearch-v0"
ACTION_SETS: tuple[str, ...] = tuple(_ACTION_SET_NAMES)


def make_kitchen_env(**kwargs: Any) -> KitchenSearchEnv:
    """A KitchenSearchEnv from config keys (``env.*`` without the batch keys)."""
    return KitchenSearchEnv(**kwargs)


# Guarded: re-importing (or reloading) the package must not re-register the id.
if ENV_ID not in gym.registry:
    gym.register(id=ENV_ID, entry_point="gazebench.envs.kitchen.env:KitchenSearchEnv")

__all__ = [
    "ACTION_SETS",
    "BACKGROUNDS",
    "COMPLEXITIES",
    "ENV_ID",
    "SPLITS",
    "TARGETS",
    "KitchenSearchEnv",
    "PeekabotReward",
    "GazeSearchReward",
    "StepState",
    "env_step_rate",
    "make_kitchen_env",
    "raw_render_rate",
    "seed_range",
    "speed_report",
    "validate_kitchen_args",
]
