"""PPO's rollouts over a worker pool: double-buffered (`env.double_buffer=true`) or lock-step.

In lock-step the pool is one group of every env: each step is one policy call on all envs
and one command to each stepping process, in which the envs that end an episode are reset as
well (TorchRL's Collector sends a second command for the resets, and does more per-step
bookkeeping while the envs wait; its batches are the same, tests/test_subproc_env.py).

Double-buffered, the pool's envs are two groups, half of each worker's envs in each. The
collector sends group 0's actions, then group 1's; while the workers render group 1 it takes
group 0's results, puts them through the env's transforms (gaze, frozen features), runs the
policy on them and sends their next actions, which the workers find queued when they finish group 1; and so on. The
workers never wait for the main process while it has the other half to work on, and the main
process's per-step work (transforms, the policy forward, TorchRL's bookkeeping) is hidden
behind rendering instead of added to it.

What PPO receives is what TorchRL's Collector gives on the same env: a [envs, T] tensordict,
each row one env's steps in order, with `next` and the reset observations carried into the
following step where an episode ended. Every action comes from the policy of this rollout:
the pipeline drains at the rollout's end, before the update. Only the policy's batch is half
the envs, so the sampled actions differ from lock-step's (the RNG is drawn in two calls), but
the order is fixed, so a seed gives one run, and a resumed run equals the uninterrupted one.
"""

from __future__ import annotations

import os
from collections.abc import Iterator

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torchrl.envs import EnvBase

# The base env's per-step entries that are not observations: they stay in `next` only.
_STEP_ONLY = ("reward",)


def can_pipeline(env: EnvBase, memory: bool) -> bool:
    """A worker pool (envs/subproc.py), and a policy without memory (whose recurrent state
    moves through the collector's carried step: that stays in TorchRL's Collector)."""
    pool = getattr(env, "base_env", env)
    return bool(getattr(pool, "groups", None)) and not memory


class PipelinedCollector:
    """Iterates rollouts of `frames_per_batch` frames, [envs, T], like TorchRL's Collector with
    `total_frames=-1`; `shutdown` as the Collector's. `device`: where the policy runs and the
    rollout is stored (the envs stay on the CPU)."""

    def __init__(
        self,
        env: EnvBase,
        policy: TensorDictModule,
        frames_per_batch: int,
        device: torch.device | None = None,
    ):
        self.env, self.policy = env, policy
        self.pool = getattr(env, "base_env", env)
        self.transform = getattr(env, "transform", None)
        n = env.batch_size.numel()
        if frames_per_batch % n:
            raise ValueError(f"frames_per_batch={frames_per_batch} is not a multiple of {n} envs")
        self.steps = frames_per_batch // n
        self.groups: list[slice] = list(self.pool.groups)  # consecutive blocks of rows
        self.device = device if device is not None and device.type != "cpu" else None
        self._roots: list[TensorDictBase] | None = None  # each group's current step
        self._out: TensorDictBase | None = None  # the rollout being written
        # torch threads while collecting: the cores the worker processes leave free, at least
        # one. In lock-step the workers wait while the policy runs, but this process's second
        # OpenMP thread (spinning, then waking) still lands on a rendering worker's core: on
        # 2 cores one thread stepped 1.61-1.73x one process against 1.49-1.55x with two
        # (docs/results/bench). `pool.workers` counts the worker processes.
        self.threads = max(1, (os.cpu_count() or 1) - self.pool.workers)

    # -- one group's step ------------------------------------------------------------------------
    def _act(self, g: int) -> None:
        root = self._roots[g]
        if self.device is not None:
            root = self._roots[g] = root.to(self.device)
        self.policy(root)
        self.pool.send_group(g, root["action"].reshape(-1).tolist())

    def _take(self, g: int) -> TensorDictBase:
        """Group g's next step from the pool: its root with `next`, as views of the pool's
        shared slot (intact until this group's step after next is sent); the group's next
        root is carried from it, copied only where envs were reset."""
        root = self._roots[g]
        nxt, fresh = self.pool.recv_group(g, copy=False)
        if self.transform is not None:
            # the shared rows are locked and the transforms add keys: a shallow copy
            nxt = self.transform._step(root, nxt.clone(recurse=False))
        step = root.set("next", nxt.to(self.device) if self.device is not None else nxt)
        carried = step.get("next").exclude(*_STEP_ONLY)
        done = nxt["done"].reshape(-1)
        if bool(done.any()):
            idx = done.nonzero().squeeze(-1)
            carried = carried.clone()  # `next` keeps the step's own values
            reset = fresh[idx]
            if self.transform is not None:
                reset = self.transform._reset(carried[idx], reset)
            carried[idx] = reset.select(*carried.keys(True, True))
        self._roots[g] = carried
        return step

    def _write(self, g: int, t: int, step: TensorDictBase) -> None:
        """Group g's step t into the rollout's rows: the rollout's one copy of the step."""
        if self._out is None:
            n, steps = self.env.batch_size.numel(), self.steps
            self._out = step.apply(
                lambda x: x.new_empty((n, steps, *x.shape[1:])), batch_size=[n, steps]
            )
        self._out[self.groups[g], t] = step

    # -- rollouts --------------------------------------------------------------------------------
    def _rollout(self) -> TensorDictBase:
        if self._roots is None:
            first = self.env.reset()  # a pending exact-resume state is restored here
            self._roots = [first[idx] for idx in self.groups]
        threads = torch.get_num_threads()
        # The policy runs while the workers render: with the torch threads of the update as
        # well, the cores are oversubscribed and OpenMP's spinning threads stall the workers.
        torch.set_num_threads(self.threads)
        try:
            return self._collect()
        finally:
            torch.set_num_threads(threads)

    def _collect(self) -> TensorDictBase:
        """Each group's step goes straight into a [envs, T] rollout allocated at its first
        step: no per-step clones, stacks or concatenations (the roots are views of the last
        step's `next`, except the rows just reset). The copy into the rollout comes after the
        group's next actions are sent, so that it overlaps with their rendering: in lock-step
        the workers would otherwise wait for it (docs/results/bench)."""
        self._out = None
        with torch.no_grad():
            for g in range(len(self.groups)):
                self._act(g)
            for t in range(self.steps):
                for g in range(len(self.groups)):
                    step = self._take(g)
                    if t + 1 < self.steps:
                        self._act(g)
                    self._write(g, t, step)
        out, self._out = self._out, None
        # The next rollout's roots outlive this one (PPO may change it in place): own copies.
        self._roots = [root.clone() for root in self._roots]
        return out

    def __iter__(self) -> Iterator[TensorDictBase]:
        while True:
            yield self._rollout()

    def shutdown(
        self, timeout: float | None = None, close_env: bool = True, raise_on_error: bool = True
    ) -> None:
        self._roots = None
        if close_env:
            self.env.close(raise_if_closed=False)
