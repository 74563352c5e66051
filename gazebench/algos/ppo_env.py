"""The env that PPO trains on: the batched KitchenSearch env plus the gaze transform.

This is the one place where a gaze source is put on an env. It sits above both
(`gazebench.envs` never imports `gazebench.gaze`), so train-ppo and bench build the same
env from the same config.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig
from torchrl.envs import EnvBase

from gazebench.envs.factory import make_vector_env


def make_ppo_env(cfg: DictConfig, seed: int, device: Any = "cpu", **overrides: Any) -> EnvBase:
    """The batched env plus, when `gaze` is set, the gaze transform in this (the main) process.

    The envs render on the CPU; a learned gaze model runs on `device` (the policy's)."""
    from torchrl.envs import TransformedEnv

    from gazebench.gaze.provider import GazeTransform, make_gaze_source, needs

    env = make_vector_env(cfg.env, cfg.reward, seed=seed, **needs(cfg), **overrides)
    source = make_gaze_source(
        cfg.gaze, int(cfg.env.resolution), seed, runs_dir=str(cfg.paths.runs_dir), device=device
    )
    if source is None:
        return env
    reward = cfg.reward
    return TransformedEnv(
        env, GazeTransform(source, reward.get("gaze_scale", 0.0), reward.get("gaze_threshold", 0.3))
    )
