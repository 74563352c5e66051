"""gazebench: a Hydra-configured experiment runner for gaze-guided RL and imitation learning."""

import os

# MuJoCo reads MUJOCO_GL only at its own import, and torchrl imports mujoco, so this must run
# before anything else in the package (MACHINE-NOTES: headless rendering).
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
