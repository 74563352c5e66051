"""The machine's ceiling for the env worker pool, measured beside it in `gazebench bench env`.

`W` independent processes, each stepping its share of the envs through the raw batched calls
alone (no pipes, no shared buffers, no waiting for one another), against the same envs in one
process through the same calls. Their ratio is how far W renderers scale on these cores at
all (shared caches, SMT siblings and memory bandwidth included): what no worker design can
beat, so that `env_workers_scaling` can be read against it.
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict

from gazebench.envs.vector import EnvFactory, InProcessVectorEnv


def step_raw_once(env: InProcessVectorEnv, actions: Sequence[int]) -> None:
    """One raw batched step of `env`, then the reset of its done envs, as a worker does."""
    n = len(actions)
    out = env.step_raw(TensorDict({"action": torch.as_tensor(actions)}, batch_size=[n]))
    done = out["done"].reshape(-1, 1)
    if bool(done.any()):
        env.reset_raw(TensorDict({"_reset": done}, batch_size=[n]))


def raw_rate(env: InProcessVectorEnv, seconds: float, seed: int) -> float:
    """Steps/s of `env`'s raw batched calls under uniform-random actions, done envs reset,
    after an untimed full reset (the renderers' start-up); env i is seeded `seed + i`."""
    n = env.batch_size.numel()
    n_actions = int(env.action_spec.space.n)
    env.seed_raw(seed)
    env.reset_raw(None)
    rng = np.random.default_rng(seed)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        step_raw_once(env, rng.integers(0, n_actions, n))
        steps += n
    return steps / (time.perf_counter() - t0)


def _alone(fns: Sequence[EnvFactory], seconds: float, seed: int, queue) -> None:
    """One of the ceiling's processes (a spawn target)."""
    torch.set_num_threads(1)
    env = InProcessVectorEnv(fns)
    try:
        queue.put(raw_rate(env, seconds, seed))
    finally:
        env.close(raise_if_closed=False)


def independent_rate(fns: Sequence[EnvFactory], workers: int, seconds: float, seed: int) -> float:
    """Summed steps/s of `workers` spawned processes, each stepping its consecutive share of
    `fns` alone for `seconds`."""
    n = len(fns)
    if workers < 1 or n % workers:
        raise ValueError(f"workers={workers} must divide the number of envs ({n})")
    per = n // workers
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [
        ctx.Process(
            target=_alone, args=(fns[w * per : (w + 1) * per], seconds, seed + w * per, queue)
        )
        for w in range(workers)
    ]
    for p in procs:
        p.start()
    try:
        rates = [queue.get(timeout=seconds + 300) for _ in procs]
    finally:
        for p in procs:
            p.join(timeout=30)
            if p.is_alive():
                p.kill()
    bad = [p.exitcode for p in procs if p.exitcode]
    if bad:
        raise RuntimeError(f"an env ceiling process failed (exit codes {bad})")
    return float(sum(rates))
