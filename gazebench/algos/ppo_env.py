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

    from gazebench.gaze.provider import make_gaze_transform, needs

    env = make_vector_env(cfg.env, cfg.reward, seed=seed, **needs(cfg), **overrides)
    transform = make_gaze_transform(cfg, seed, device=device)
    return env if transform is None else TransformedEnv(env, transform)
