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
_BATCH_KEYS = ("id", "num_envs", "workers", "double_buffer", "main_envs")
# Keys of `reward:` that the main process applies (gaze reward), not the env's reward object.
_MAIN_PROCESS_REWARD_KEYS = ("gaze_scale", "gaze_threshold", "gaze_shaping")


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
    main = OmegaConf.select(env_cfg, "main_envs", default=0)
    if main != "auto":
        if not isinstance(main, int) or isinstance(main, bool) or not 0 <= main < num_envs:
            raise ConfigError(
                f"env.main_envs={main!r}: must be auto or an integer from 0 to "
                f"env.num_envs-1={num_envs - 1}"
            )
        if main and workers == 1:
            raise ConfigError(
                f"env.main_envs={main}: with env.workers=1 this process steps every env "
                "(or, double-buffered, one worker process does); use auto or 0"
            )
        if main and (num_envs - main) % (workers - 1):
            raise ConfigError(
                f"env.main_envs={main}: the other {num_envs - main} envs must divide over the "
                f"env.workers-1={workers - 1} worker processes"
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


def worker_layout(
    env_cfg: DictConfig, num_envs: int, workers: int, buffered: bool
) -> tuple[int, int]:
    """(worker processes, envs this process steps) for `env.workers` stepping processes.

    `env.main_envs`: auto (the default) lets this process step an equal share in lock-step,
    beside workers-1 worker processes, and none when double-buffered (it runs the policy while
    the workers render); 0 puts every env in `workers` worker processes; k > 0 steps k here
    and the rest in workers-1 worker processes. Configs recorded before it existed read 0, the
    layout they ran (the steps are the same under every layout; only the speed differs). One
    stepping process in lock-step is this process alone: (0, num_envs)."""
    main = OmegaConf.select(env_cfg, "main_envs", default=0)
    if workers == 1:
        return (1, 0) if buffered else (0, num_envs)
    if main == "auto":
        main = 0 if buffered else num_envs // workers
    return (workers - 1, main) if main else (workers, 0)


def double_buffer(env_cfg: DictConfig, num_envs: int, workers: int) -> bool:
    """Whether this config's envs run double-buffered in worker processes (envs/subproc.py):
    `env.double_buffer` (false in configs recorded before it existed, so their runs resume as
    they ran) and an even number of envs a worker; otherwise lock-step. With workers=1 it means
    one worker process rendering while this process runs the policy."""
    if not OmegaConf.select(env_cfg, "double_buffer", default=False):
        return False
    procs, main = worker_layout(env_cfg, num_envs, workers, buffered=True)
    if main % 2 or ((num_envs - main) // procs) % 2:
        log.info(
            "env.double_buffer: %d envs over %d workers (main_envs %d) is an odd number for a "
            "process; lock-step",
            num_envs,
            workers,
            main,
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
    procs, main = worker_layout(env_cfg, n, workers, buffered)
    if not procs:
        env: EnvBase = _vector(kwargs, reward, n, with_mask, with_segmentation)
    else:
        from gazebench.envs.subproc import SubprocVectorEnv

        fns = [functools.partial(make_single_env, kwargs, reward) for _ in range(n)]
        env = SubprocVectorEnv(
            fns,
            procs,
            double_buffer=buffered,
            main_envs=main,
            with_mask=with_mask,
            with_segmentation=with_segmentation,
        )
    env.set_seed(seed)
    return env
