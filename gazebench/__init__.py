"""gazebench: a Hydra-configured experiment runner for gaze-guided RL and imitation learning."""

import os

# MuJoCo reads MUJOCO_GL only at its own import, and torchrl imports mujoco, so this must run
# before anything else in the package (without it MuJoCo looks for a display and fails headless).
os.environ.setdefault("MUJOCO_GL", "egl")
# Mesa's llvmpipe splits each frame over worker threads; for 32-224 px frames the hand-off
# costs more than it saves and competes with torch for the cores, so frames render in the
# calling thread (`gazebench bench env` times it against LP_NUM_THREADS unset). GPU drivers
# ignore it.
os.environ.setdefault("LP_NUM_THREADS", "0")
# torch's OpenMP (libgomp) keeps each thread spinning for GOMP_SPINCOUNT iterations after a
# parallel region ends; its default (300,000) is several ms of a busy core per region, which
# env worker processes rendering beside the main process lose: on 2 cores, 2 workers stepped 16
# envs at 898 steps/s with it and 1484-1698 with 1,000 (`gazebench bench env`, AMD EPYC). The
# update's back-to-back kernels still find their threads spinning (train step within noise).
# libgomp reads it when torch loads: a script that imports torch before gazebench keeps the
# default in its own process (the env workers it spawns still inherit this value).
os.environ.setdefault("GOMP_SPINCOUNT", "10000")

__version__ = "0.1.0"

# `import gazebench` is enough for gymnasium.make("gazebench/KitchenSearch-v0"): the entry
# point is a string, so nothing heavy (MuJoCo, the renderer) loads until an env is made.
import gymnasium as _gym  # noqa: E402

KITCHEN_ENV_ID = "gazebench/KitchenSearch-v0"
if KITCHEN_ENV_ID not in _gym.registry:
    _gym.register(id=KITCHEN_ENV_ID, entry_point="gazebench.envs.kitchen.env:KitchenSearchEnv")
