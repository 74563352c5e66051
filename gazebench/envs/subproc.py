"""N envs over W worker processes, stepped in parallel, results in shared memory.

Each worker runs an `InProcessVectorEnv` over its share of the envs and writes its step (or
reset) tensordict into a shared-memory tensordict that the main process reads; the pipe
carries only the command and a one-word reply. TorchRL's ParallelEnv does the same job with
far more per-step machinery, enough that on 2 cores it stepped KitchenSearch slower than one
process alone (`gazebench bench env` prints the 1-worker and the all-workers rates).

Rendering is single-threaded and CPU-bound, so W workers render W frames at once. In lock-step
(TorchRL's `step`) the main process waits while they render, and they wait while it runs the
policy. With `double_buffer=True` each worker's envs are two halves (groups 0 and 1): the main
process sends group 0's actions and then group 1's, and while the workers render group 1 it
handles group 0's results and runs the policy on them (EnvPool-style; `send_group` /
`recv_group`, driven by `gazebench.algos.pipeline.PipelinedCollector`). Each env's action
still comes from the current policy; only the batch the policy sees is half as large.
"""

from __future__ import annotations

import multiprocessing.connection
from collections.abc import Callable, Sequence
from typing import Any

import torch
import torch.multiprocessing as mp
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from gazebench.envs.vector import (
    EnvFactory,
    InProcessVectorEnv,
    as_row_state,
    merge_states,
    take_rows,
)

# What a dead worker's pipe raises on the parent's side (BrokenPipeError and
# ConnectionResetError are OSErrors).
_DEAD_PIPE = (EOFError, OSError)


class WorkerDied(RuntimeError):
    """An env worker process died (e.g. SIGKILL, the OOM killer). `restart()` replaces the
    pool; the caller restores a state it saved (`get_state`) and redoes the rollout."""


def _worker(
    conn: multiprocessing.connection.Connection,
    parts: Sequence[Sequence[EnvFactory]],
    kwargs: dict[str, Any],
    step_bufs: Sequence[TensorDictBase],
    reset_bufs: Sequence[TensorDictBase],
) -> None:
    """Steps its parts (runs of consecutive env rows: one, or one per double-buffer group),
    each an InProcessVectorEnv writing into its own rows of the shared buffers."""
    torch.set_num_threads(1)  # the main process owns the torch threads
    envs = [InProcessVectorEnv(fns, **kwargs) for fns in parts]

    def reset(h: int, flags: Sequence[bool] | None) -> None:
        td = None
        if flags is not None:
            td = reset_bufs[h].empty()
            td.set("_reset", torch.tensor(flags, dtype=torch.bool).reshape(-1, 1))
        reset_bufs[h].update_(envs[h].reset_raw(td))

    def step(h: int, actions: Sequence[int]) -> TensorDictBase:
        td = step_bufs[h].empty()
        td.set("action", torch.tensor(actions, dtype=torch.int64))
        out = envs[h].step_raw(td)
        step_bufs[h].update_(out)
        return out

    try:
        while True:
            try:
                cmd, arg = conn.recv()
            except _DEAD_PIPE:  # the parent is gone, or dropped the pool without close()
                break
            if cmd == "step":  # arg: each part's actions, as lists of ints
                for h, actions in enumerate(arg):
                    step(h, actions)
                conn.send("ok")
            elif cmd == "step_half":  # arg: (part, its actions); done envs reset at once
                h, actions = arg
                done = step(h, actions)["done"].reshape(-1)
                if bool(done.any()):
                    reset(h, done.tolist())
                conn.send("ok")
            elif cmd == "reset":  # arg: None (every env) or each part's flags (which envs)
                for h in range(len(envs)):
                    reset(h, None if arg is None else arg[h])
                conn.send("ok")
            elif cmd == "seed":  # arg: each part's base seed (env i of a part gets base + i)
                for h, base in enumerate(arg):
                    envs[h].seed_raw(base)
                conn.send("ok")
            elif cmd == "get_state":
                conn.send([e.get_state() for e in envs])
            elif cmd == "load_state":  # arg: each part's state
                for e, part in zip(envs, arg, strict=True):
                    e.load_state(part)
                conn.send("ok")
            elif cmd == "close":
                break
    finally:
        for e in envs:
            e.close(raise_if_closed=False)
        conn.close()


class SubprocVectorEnv(EnvBase):
    """Like InProcessVectorEnv (same specs, outputs and exact-resume state), over workers.

    Without double buffering worker w steps env rows [w * per, (w + 1) * per). With
    `double_buffer=True` (an even number of envs a worker) the rows are two groups, `groups[g]`
    = rows [g * n/2, (g + 1) * n/2), and worker w steps the w-th run of n / (2 workers) rows
    of each, so that each group is one block of rows for `send_group`/`recv_group` (no gather)
    and every worker renders in both. TorchRL's `step`/`reset` work as before, on all envs.
    `get_state` is an InProcessVectorEnv's state of all n envs in row order, whatever the
    layout, so a state saved under one number of workers loads under another."""

    def __init__(
        self,
        env_fns: Sequence[EnvFactory],
        workers: int,
        double_buffer: bool = False,
        **kwargs: Any,
    ):
        n = len(env_fns)
        if workers < 1 or n % workers:
            raise ValueError(f"workers={workers} must divide the number of envs ({n})")
        per = n // workers
        if double_buffer and per % 2:
            raise ValueError(
                f"double buffering splits each worker's envs in two halves: "
                f"{n} envs over {workers} workers is {per} a worker"
            )
        # Specs from an unstarted copy in this process (KitchenSearch opens GL only on reset).
        proto = InProcessVectorEnv(env_fns, **kwargs)
        super().__init__(device="cpu", batch_size=torch.Size([n]))
        self.observation_spec = proto.observation_spec.clone()
        self.action_spec = proto.action_spec.clone()
        self.reward_spec = proto.reward_spec.clone()
        proto.close(raise_if_closed=False)
        self.num_envs, self.workers = n, workers
        if double_buffer:
            q = per // 2
            self.groups = [slice(g * n // 2, (g + 1) * n // 2) for g in range(2)]
            self._parts = [
                [slice(g.start + w * q, g.start + (w + 1) * q) for g in self.groups]
                for w in range(workers)
            ]
        else:
            self.groups: list[slice] = []
            self._parts = [[slice(w * per, (w + 1) * per)] for w in range(workers)]
        self._step_buf = self._step_template(proto, n).share_memory_()
        self._reset_buf = self._reset_template(proto, n).share_memory_()
        self._env_fns, self._kwargs = list(env_fns), kwargs
        self._conns: list[multiprocessing.connection.Connection] = []
        self._procs: list[Any] = []
        self._start()
        # EnvBase starts "closed" (only its wrappers open): open, a collector's shutdown and
        # garbage collection close the workers
        self.is_closed = False

    def _start(self) -> None:
        if mp.get_start_method(allow_none=True) not in (None, "spawn", "fork", "forkserver"):
            # A joblib worker (hydra/launcher=joblib) runs under loky's start method, which a
            # spawned child inherits in its preparation data and cannot set ("cannot find
            # context for 'loky'"): the workers must start under plain spawn.
            mp.set_start_method("spawn", force=True)
        ctx = mp.get_context("spawn")
        for parts in self._parts:
            parent, child = ctx.Pipe()
            p = ctx.Process(
                target=_worker,
                args=(
                    child,
                    [self._env_fns[r] for r in parts],
                    self._kwargs,
                    [self._step_buf[r] for r in parts],
                    [self._reset_buf[r] for r in parts],
                ),
                daemon=True,
            )
            p.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(p)

    def restart(self) -> None:
        """Replace every worker with a fresh one (their envs start unseeded and unreset): what
        follows a WorkerDied, before `load_state` of a state saved earlier."""
        for p in self._procs:
            if p.is_alive():
                p.kill()
            p.join(timeout=5)
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []
        self._start()

    def worker_pids(self) -> list[int]:
        return [p.pid for p in self._procs]

    @staticmethod
    def _step_template(proto: InProcessVectorEnv, n: int) -> TensorDictBase:
        td = proto.full_observation_spec.zero()
        td.update(proto.full_done_spec.zero())
        td.update(proto.full_reward_spec.zero())
        # `truncated` is the envs' own output beside the done spec's entries: without it here
        # the workers' values would be dropped (TorchRL would fill in all False)
        td.set("truncated", torch.zeros(n, 1, dtype=torch.bool))
        return td

    @staticmethod
    def _reset_template(proto: InProcessVectorEnv, n: int) -> TensorDictBase:
        td = proto.full_observation_spec.zero()
        td.update(proto.full_done_spec.zero())
        td.set("truncated", torch.zeros(n, 1, dtype=torch.bool))
        return td

    def _died(self, i: int) -> WorkerDied:
        p = self._procs[i]
        return WorkerDied(f"env worker {i} (pid {p.pid}) died (exit code {p.exitcode})")

    def _send(self, messages: Sequence[tuple[str, Any]]) -> None:
        """One message to each worker, in worker order."""
        i = 0  # the worker being talked to, for the message
        try:
            for i, (conn, message) in enumerate(zip(self._conns, messages, strict=True)):  # noqa: B007
                conn.send(message)
        except _DEAD_PIPE as e:
            raise self._died(i) from e

    def _recv(self) -> list[Any]:
        """One reply from each worker, in worker order."""
        i, out = 0, []
        try:
            for i, conn in enumerate(self._conns):  # noqa: B007 (i names the worker on failure)
                out.append(conn.recv())
        except _DEAD_PIPE as e:
            raise self._died(i) from e
        return out

    def _call(self, make: Callable[[int, list[slice]], tuple[str, Any]]) -> list[Any]:
        self._send([make(i, parts) for i, parts in enumerate(self._parts)])
        return self._recv()

    # -- double buffering ----------------------------------------------------------------------
    def send_group(self, g: int, actions: Sequence[int]) -> None:
        """Start stepping group g (rows `groups[g]`) with `actions`, one per row; the envs that
        end an episode are reset in the same command."""
        start = self.groups[g].start
        self._send(
            [
                ("step_half", (g, list(actions[r.start - start : r.stop - start])))
                for r in (parts[g] for parts in self._parts)
            ]
        )

    def recv_group(self, g: int, copy: bool = True) -> tuple[TensorDictBase, TensorDictBase]:
        """Wait for group g's step (groups are received in the order sent): its rows' next
        observations, rewards and done flags (a copy, or with `copy=False` the shared rows
        themselves), and the shared reset rows, where the envs that were done hold their first
        observation (read shared rows before the group's next send)."""
        self._recv()
        rows = self.groups[g]
        step = self._step_buf[rows]
        return (step.clone() if copy else step), self._reset_buf[rows]

    def _set_seed(self, seed: int | None) -> None:
        base = 0 if seed is None else int(seed)
        self._call(lambda i, parts: ("seed", [base + r.start for r in parts]))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(self.num_envs)

        # Plain lists through the pipe: a pickled tensor goes through torch's shared-memory
        # reduction (a new segment and a file descriptor per message), some 30 times the
        # cost of a short list's round trip (docs/results/bench).
        flags = None if mask is None else mask.tolist()
        self._call(lambda i, parts: ("reset", None if flags is None else [flags[r] for r in parts]))
        return self._reset_buf.clone()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict["action"].reshape(self.num_envs).tolist()
        self._call(lambda i, parts: ("step", [actions[r] for r in parts]))
        return self._step_buf.clone()

    def get_state(self) -> dict:
        """An InProcessVectorEnv state of all envs, in row order."""
        by_worker = self._call(lambda i, parts: ("get_state", None))
        pieces = sorted(
            (r.start, st)
            for parts, states in zip(self._parts, by_worker, strict=True)
            for r, st in zip(parts, states, strict=True)
        )
        return merge_states([st for _, st in pieces])

    def load_state(self, state: dict) -> None:
        """The next full reset restores `state` (from `get_state` under any layout)."""
        rows = as_row_state(state)
        self._call(lambda i, parts: ("load_state", [take_rows(rows, r) for r in parts]))

    def close(self, *, raise_if_closed: bool = True) -> None:
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=5)
        self._conns, self._procs = [], []
        super().close(raise_if_closed=False)
