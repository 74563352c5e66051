"""Env factories: config -> KitchenSearch envs -> one batched TorchRL env (optionally workers).

Envs know nothing of gaze: the gaze transform goes on the batch in one place above them,
`gazebench.algos.ppo_env.make_ppo_env`."""

from __future__ import annotations

import functools
import logging
from typing import Any

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from torchrl.envs import EnvBase

from gazebench.envs.vector import InProcessVectorEnv
from gazebench.runtime.errors import ConfigError

log = logging.getLogger(__name__)

# Keys of `env:` that configure the batch, not a single env.
# "id": a key of configs saved before it was removed (never read); old checkpoints still load
_BATCH_KEYS = ("id", "num_envs", "workers", "double_buffer")
# Keys of `reward:` that the main process applies (gaze reward), not the env's reward object.
_MAIN_PROCESS_REWARD_KEYS = ("gaze_scale", "gaze_threshold")


def env_kwargs(env_cfg: DictConfig, **overrides: Any) -> dict[str, Any]:
    """One env's constructor arguments. The curriculum's length is given in frames of the
    whole batch (`env.curriculum_frames`); each env counts its own steps, so it gets
    frames / num_envs."""
    kw = {
        k: v
        for k, v in OmegaConf.to_container(env_cfg, resolve=True).items()
        if k not in _BATCH_KEYS
    }
    frames = kw.pop("curriculum_frames", 0)
    if kw.get("curriculum_start_m") is not None:
        kw["curriculum_steps"] = -(-int(frames) // int(env_cfg.num_envs))
    kw.update(overrides)
    return kw


def reward_config(reward_cfg: DictConfig) -> dict[str, Any]:
    return {
        k: v
        for k, v in OmegaConf.to_container(reward_cfg, resolve=True).items()
        if k not in _MAIN_PROCESS_REWARD_KEYS
    }


def make_single_env(kwargs: dict[str, Any], reward: dict[str, Any] | None):
    from gazebench.envs.kitchen import make_kitchen_env

    try:
        return make_kitchen_env(reward=instantiate(reward) if reward else None, **kwargs)
    except ValueError as e:
        raise ConfigError(str(e)) from e


def _vector(
    kwargs: dict[str, Any],
    reward: dict[str, Any] | None,
    n: int,
    with_mask: bool,
    with_segmentation: bool,
) -> InProcessVectorEnv:
    fns = [functools.partial(make_single_env, kwargs, reward) for _ in range(n)]
    return InProcessVectorEnv(fns, with_mask=with_mask, with_segmentation=with_segmentation)


def validate_env_config(env_cfg: DictConfig) -> None:
    """Check the batch keys here and every env key with the env's own validator."""
    from gazebench.envs.kitchen import validate_kitchen_args

    num_envs, workers = env_cfg.num_envs, env_cfg.workers
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ConfigError(f"env.num_envs={num_envs!r}: must be a positive integer")
    if (
        not isinstance(workers, int)
        or isinstance(workers, bool)
        or workers < 1
        or num_envs % workers
    ):
        raise ConfigError(
            f"env.workers={workers!r}: must be a positive divisor of env.num_envs={num_envs}"
        )
    if not isinstance(env_cfg.get("double_buffer", False), bool):
        raise ConfigError(f"env.double_buffer={env_cfg.double_buffer!r}: must be true or false")
    frames = env_cfg.get("curriculum_frames", 0)
    if not isinstance(frames, int) or isinstance(frames, bool) or frames < 0:
        raise ConfigError(f"env.curriculum_frames={frames!r}: must be a non-negative integer")
    try:
        validate_kitchen_args(**env_kwargs(env_cfg))
    except ValueError as e:
        raise ConfigError(str(e)) from e


def double_buffer(env_cfg: DictConfig, num_envs: int, workers: int) -> bool:
    """Whether this config's envs run double-buffered in worker processes (envs/subproc.py):
    `env.double_buffer` (false in configs recorded before it existed, so their runs resume as
    they ran) and an even number of envs a worker; otherwise lock-step. With workers=1 it means
    one worker process rendering while this process runs the policy."""
    if not OmegaConf.select(env_cfg, "double_buffer", default=False):
        return False
    if (num_envs // workers) % 2:
        log.info(
            "env.double_buffer: %d envs over %d workers is an odd number a worker; lock-step",
            num_envs,
            workers,
        )
        return False
    return True


def make_vector_env(
    env_cfg: DictConfig,
    reward_cfg: DictConfig | None,
    seed: int,
    with_mask: bool = False,
    with_segmentation: bool = False,
    num_envs: int | None = None,
    **overrides: Any,
) -> EnvBase:
    """`num_envs` envs (default env.num_envs) over env.workers processes, seeded from `seed`."""
    validate_env_config(env_cfg)
    kwargs = env_kwargs(env_cfg, **overrides)
    reward = reward_config(reward_cfg) if reward_cfg is not None else None
    n = int(num_envs or env_cfg.num_envs)
    workers = int(env_cfg.workers) if num_envs is None else 1
    buffered = num_envs is None and double_buffer(env_cfg, n, workers)
    if workers == 1 and not buffered:
        env: EnvBase = _vector(kwargs, reward, n, with_mask, with_segmentation)
    else:
        from gazebench.envs.subproc import SubprocVectorEnv

        fns = [functools.partial(make_single_env, kwargs, reward) for _ in range(n)]
        env = SubprocVectorEnv(
            fns,
            workers,
            double_buffer=buffered,
            with_mask=with_mask,
            with_segmentation=with_segmentation,
        )
    env.set_seed(seed)
    return env
