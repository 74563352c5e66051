"""Env steps/s of 16 kitchen envs through the raw batched calls only (no TorchRL Collector,
no TensorDict bookkeeping beyond the envs' own): in this process, in 2 independent processes
(the machine's ceiling: nothing shared, no waiting), over 2 worker processes in lock-step, and
this process stepping k envs beside one worker (docs/results/bench, "Fifth session" and
"Sixth session"). It separates the worker pool's own scaling from the collector path's.

    python scripts/env_layout_probe.py [--seconds 12] [--rounds 2]

A diagnostic: it drives the pool through its private worker commands.
"""

from __future__ import annotations

import argparse
import functools
import statistics
import time

import numpy as np
import torch

import gazebench  # noqa: F401  (sets MUJOCO_GL before mujoco loads)
from gazebench.bench.env_ceiling import independent_rate, step_raw_once
from gazebench.envs.factory import env_kwargs, make_single_env, reward_config
from gazebench.envs.subproc import SubprocVectorEnv
from gazebench.envs.vector import InProcessVectorEnv
from gazebench.runtime.hydra_entry import composer

N_ENVS = 16


def _fns(cfg, n: int) -> list:
    kwargs, reward = env_kwargs(cfg.env), reward_config(cfg.reward)
    return [functools.partial(make_single_env, kwargs, reward) for _ in range(n)]


def rate(pool: SubprocVectorEnv | None, own: InProcessVectorEnv | None, seconds: float) -> float:
    """Steps/s of `pool` (lock-step worker commands) and `own` (stepped here meanwhile)."""
    n_pool = pool.num_envs if pool is not None else 0
    n_own = own.batch_size.numel() if own is not None else 0
    if pool is not None:
        pool._call(lambda i, parts: ("reset", None))
    if own is not None:
        own.reset_raw(None)
    rng, steps, t0 = np.random.default_rng(0), 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        actions = rng.integers(0, 7, n_pool + n_own).tolist()
        if pool is not None:
            pool._send([("step", [actions[p[0].start : p[0].stop]]) for p in pool._parts])
        if own is not None:
            step_raw_once(own, actions[n_pool:])
        if pool is not None:
            pool._recv()
            done = pool._step_buf["done"].reshape(-1)
            if bool(done.any()):  # the done envs reset, one more round trip, as lock-step does
                flags = done.tolist()
                pool._call(lambda i, parts, f=flags: ("reset", [f[r] for r in parts]))
        steps += n_pool + n_own
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(1)
    with composer() as compose:
        cfg = compose("bench", [])
    layouts = {
        "in-process": (0, N_ENVS),
        "2 independent processes x 8": (-2, 0),
        "2 workers x 8, lock-step": (2, 0),
        "this process 8 + 1 worker 8": (1, 8),
        "this process 6 + 1 worker 10": (1, 6),
    }
    rates: dict[str, list[float]] = {name: [] for name in layouts}
    for _ in range(args.rounds):  # interleaved, so load drift hits every layout alike
        for name, (workers, own_n) in layouts.items():
            if workers < 0:
                fns = _fns(cfg, N_ENVS)
                rates[name].append(independent_rate(fns, -workers, args.seconds, seed=2000))
                continue
            pool = None
            if workers:
                pool = SubprocVectorEnv(_fns(cfg, N_ENVS - own_n), workers)
                pool.set_seed(0)
            own = None
            if own_n:
                own = InProcessVectorEnv(_fns(cfg, own_n))
                own.seed_raw(1000)
            rates[name].append(rate(pool, own, args.seconds))
            for env in (pool, own):
                if env is not None:
                    env.close(raise_if_closed=False)
    base = statistics.median(rates["in-process"])
    for name, r in rates.items():
        med = statistics.median(r)
        print(
            f"{name:<30} {med:7.0f} steps/s  x{med / base:.3f}  (rounds: {[round(v) for v in r]})"
        )


if __name__ == "__main__":
    main()
