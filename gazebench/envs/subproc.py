"""N envs over W worker processes, stepped in parallel, results in shared memory.

Each worker runs an `InProcessVectorEnv` over its share of the envs and writes its step (or
reset) tensordict into a shared-memory tensordict that the main process reads; the pipe
carries only the command and a one-word reply. TorchRL's ParallelEnv does the same job with
far more per-step machinery, enough that on 2 cores it stepped KitchenSearch slower than one
process alone (`gazebench bench env` prints the 1-worker and the all-workers rates).

Rendering is single-threaded and CPU-bound, so W workers render W frames at once. In lock-step
the main process waits while they render, and they wait while it runs the policy; with
`main_envs` it steps a share of the envs itself meanwhile instead of waiting. With
`double_buffer=True` each worker's envs are two halves (groups 0 and 1): the main process
sends group 0's actions and then group 1's, and while the workers render group 1 it handles
group 0's results and runs the policy on them (EnvPool-style; `send_group` /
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

# Shared step (and reset) buffers that `send_group` rotates through, per group. The collector
# keeps a group's step t as views of its slot while step t + 1 renders into the next one, and
# copies it into the rollout then, so that the copy overlaps with the workers' rendering
# instead of following it (algos/pipeline.py): step t - 1's slot (the root of step t), step
# t's and step t + 1's are in use at once.
SLOTS = 3


class WorkerDied(RuntimeError):
    """An env worker process died (e.g. SIGKILL, the OOM killer). `restart()` replaces the
    pool; the caller restores a state it saved (`get_state`) and redoes the rollout."""


class _Part:
    """The envs one process steps: runs of consecutive env rows (one, or one per double-buffer
    group), each an InProcessVectorEnv writing into its own rows of the shared buffers. A
    worker process runs one; with `main_envs` the main process runs one as well."""

    def __init__(
        self,
        parts: Sequence[Sequence[EnvFactory]],
        kwargs: dict[str, Any],
        step_bufs: Sequence[Sequence[TensorDictBase]],
        reset_bufs: Sequence[Sequence[TensorDictBase]],
    ):
        self.envs = [InProcessVectorEnv(fns, **kwargs) for fns in parts]
        # [slot][part]: each part's rows of each shared slot
        self.step_bufs, self.reset_bufs = step_bufs, reset_bufs

    def _reset(self, h: int, flags: Sequence[bool] | None, slot: int = 0) -> None:
        buf = self.reset_bufs[slot][h]
        td = None
        if flags is not None:
            td = buf.empty()
            td.set("_reset", torch.tensor(flags, dtype=torch.bool).reshape(-1, 1))
        buf.update_(self.envs[h].reset_raw(td))

    def _step(self, h: int, actions: Sequence[int], slot: int = 0) -> TensorDictBase:
        buf = self.step_bufs[slot][h]
        td = buf.empty()
        td.set("action", torch.tensor(actions, dtype=torch.int64))
        out = self.envs[h].step_raw(td)
        buf.update_(out)
        return out

    def handle(self, cmd: str, arg: Any) -> Any:
        """One command (see SubprocVectorEnv); its reply."""
        if cmd == "step":  # arg: each part's actions, as lists of ints
            for h, actions in enumerate(arg):
                self._step(h, actions)
        elif cmd == "step_half":  # arg: (part, slot, its actions); done envs reset at once
            h, slot, actions = arg
            done = self._step(h, actions, slot)["done"].reshape(-1)
            if bool(done.any()):
                self._reset(h, done.tolist(), slot)
        elif cmd == "reset":  # arg: None (every env) or each part's flags (which envs)
            for h in range(len(self.envs)):
                self._reset(h, None if arg is None else arg[h])
        elif cmd == "seed":  # arg: each part's base seed (env i of a part gets base + i)
            for h, base in enumerate(arg):
                self.envs[h].seed_raw(base)
        elif cmd == "get_state":
            return [e.get_state() for e in self.envs]
        elif cmd == "load_state":  # arg: each part's state
            for e, part in zip(self.envs, arg, strict=True):
                e.load_state(part)
        else:
            raise ValueError(f"unknown env worker command {cmd!r}")
        return "ok"

    def close(self) -> None:
        for e in self.envs:
            e.close(raise_if_closed=False)


def _worker(
    conn: multiprocessing.connection.Connection,
    parts: Sequence[Sequence[EnvFactory]],
    kwargs: dict[str, Any],
    step_bufs: Sequence[TensorDictBase],
    reset_bufs: Sequence[TensorDictBase],
) -> None:
    torch.set_num_threads(1)  # the main process owns the torch threads
    part = _Part(parts, kwargs, step_bufs, reset_bufs)
    try:
        while True:
            try:
                cmd, arg = conn.recv()
            except _DEAD_PIPE:  # the parent is gone, or dropped the pool without close()
                break
            if cmd == "close":
                break
            conn.send(part.handle(cmd, arg))
    finally:
        part.close()
        conn.close()


def layout(
    n: int, workers: int, main_envs: int = 0, double_buffer: bool = False
) -> tuple[list[slice], list[list[slice]]]:
    """(groups, parts): the double-buffer groups (none in lock-step) and each stepping
    process's runs of env rows, the main process's first when `main_envs` > 0.

    The main process steps rows [0, main_envs) (in double buffering, main_envs / 2 rows at the
    start of each group) and the `workers` worker processes an equal share of the rest, in
    order. Raises ValueError, naming what does not divide."""
    rest = n - main_envs
    if workers < 1 or not 0 <= main_envs < n or rest % workers:
        raise ValueError(
            f"{n} envs: {workers} workers must divide the {rest} envs beside main_envs="
            f"{main_envs} (0 <= main_envs < {n})"
        )
    shares = ([main_envs] if main_envs else []) + [rest // workers] * workers
    if not double_buffer:
        starts = [sum(shares[:i]) for i in range(len(shares))]
        return [], [[slice(a, a + s)] for a, s in zip(starts, shares, strict=True)]
    if any(s % 2 for s in shares):
        raise ValueError(
            f"double buffering splits each process's envs in two halves: {n} envs as "
            f"{'main ' + str(main_envs) + ' + ' if main_envs else ''}{workers} x {rest // workers}"
        )
    half = n // 2
    groups = [slice(0, half), slice(half, n)]
    parts, offsets = [], [0, half]
    for s in shares:
        q = s // 2
        parts.append([slice(o, o + q) for o in offsets])
        offsets = [o + q for o in offsets]
    return groups, parts


class SubprocVectorEnv(EnvBase):
    """Like InProcessVectorEnv (same specs, outputs and exact-resume state), over workers.

    Without double buffering worker w steps env rows [w * per, (w + 1) * per). With
    `double_buffer=True` (an even number of envs a worker) the rows are two groups, `groups[g]`
    = rows [g * n/2, (g + 1) * n/2), and worker w steps the w-th run of n / (2 workers) rows
    of each, so that each group is one block of rows for `send_group`/`recv_group` (no gather)
    and every worker renders in both. TorchRL's `step`/`reset` work as before, on all envs.

    With `main_envs` > 0 this process steps the first `main_envs` rows itself (half of them at
    the start of each group when double-buffered), after sending the workers theirs, and the
    workers share the rest (`layout`). In lock-step this process would otherwise sit waiting
    while the workers render: on 2 cores, this process and one worker render side by side with
    one pipe round trip a step instead of two, and a smaller share here balances this
    process's own per-step work (docs/results/bench).

    `get_state` is an InProcessVectorEnv's state of all n envs in row order, whatever the
    layout, so a state saved under one layout loads under another."""

    def __init__(
        self,
        env_fns: Sequence[EnvFactory],
        workers: int,
        double_buffer: bool = False,
        main_envs: int = 0,
        **kwargs: Any,
    ):
        n = len(env_fns)
        groups, parts = layout(n, workers, main_envs, double_buffer)
        # Specs from an unstarted copy in this process (KitchenSearch opens GL only on reset).
        proto = InProcessVectorEnv(env_fns, **kwargs)
        super().__init__(device="cpu", batch_size=torch.Size([n]))
        self.observation_spec = proto.observation_spec.clone()
        self.action_spec = proto.action_spec.clone()
        self.reward_spec = proto.reward_spec.clone()
        proto.close(raise_if_closed=False)
        self.num_envs, self.workers, self.main_envs = n, workers, main_envs
        # Lock-step is one group of every row: PipelinedCollector steps it in one command a
        # step, resets included, as TorchRL's Collector would in one or two.
        self.groups: list[slice] = groups or [slice(0, n)]
        self._parts = parts  # every stepping process's rows, this process's first if main_envs
        step, reset = self._step_template(proto, n), self._reset_template(proto, n)
        self._step_bufs = [step.clone().share_memory_() for _ in range(SLOTS)]
        self._reset_bufs = [reset.clone().share_memory_() for _ in range(SLOTS)]
        # slot 0 serves TorchRL's step/reset and every command but send_group's
        self._step_buf, self._reset_buf = self._step_bufs[0], self._reset_bufs[0]
        self._slots = [0] * len(self.groups)  # each group's slot of its step in flight
        self._env_fns, self._kwargs = list(env_fns), kwargs
        self._conns: list[multiprocessing.connection.Connection] = []
        self._procs: list[Any] = []
        self._local: _Part | None = None
        self._start()
        # EnvBase starts "closed" (only its wrappers open): open, a collector's shutdown and
        # garbage collection close the workers
        self.is_closed = False

    def _part_args(self, parts: list[slice]) -> tuple:
        return (
            [self._env_fns[r] for r in parts],
            self._kwargs,
            [[buf[r] for r in parts] for buf in self._step_bufs],
            [[buf[r] for r in parts] for buf in self._reset_bufs],
        )

    def _start(self) -> None:
        if mp.get_start_method(allow_none=True) not in (None, "spawn", "fork", "forkserver"):
            # A joblib worker (hydra/launcher=joblib) runs under loky's start method, which a
            # spawned child inherits in its preparation data and cannot set ("cannot find
            # context for 'loky'"): the workers must start under plain spawn.
            mp.set_start_method("spawn", force=True)
        ctx = mp.get_context("spawn")
        remote = self._parts
        if self.main_envs:
            self._local = _Part(*self._part_args(self._parts[0]))
            remote = self._parts[1:]
        for parts in remote:
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker, args=(child, *self._part_args(parts)), daemon=True)
            p.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(p)

    def restart(self) -> None:
        """Replace every worker with a fresh one (their envs start unseeded and unreset), and
        this process's envs too: what follows a WorkerDied, before `load_state` of a state
        saved earlier."""
        for p in self._procs:
            if p.is_alive():
                p.kill()
            p.join(timeout=5)
        for conn in self._conns:
            conn.close()
        if self._local is not None:
            self._local.close()
        self._conns, self._procs, self._local = [], [], None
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

    def _send(self, messages: Sequence[tuple[str, Any]]) -> Any:
        """One message to each stepping process, in `_parts` order: the workers' go out first,
        then this process handles its own (when main_envs) and returns its reply."""
        mine = None
        if self._local is not None:
            mine, messages = messages[0], messages[1:]
        i = 0  # the worker being talked to, for the message
        try:
            for i, (conn, message) in enumerate(zip(self._conns, messages, strict=True)):  # noqa: B007
                conn.send(message)
        except _DEAD_PIPE as e:
            raise self._died(i) from e
        return None if mine is None else self._local.handle(*mine)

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
        """Each stepping process's reply to its `make(i, its parts)`, in `_parts` order."""
        mine = self._send([make(i, parts) for i, parts in enumerate(self._parts)])
        theirs = self._recv()
        return theirs if self._local is None else [mine, *theirs]

    # -- double buffering ----------------------------------------------------------------------
    def send_group(self, g: int, actions: Sequence[int]) -> None:
        """Start stepping group g (rows `groups[g]`) with `actions`, one per row; the envs that
        end an episode are reset in the same command. This process's own rows of the group
        (main_envs) are stepped before it returns. Each send writes the next of `SLOTS`
        shared slots, so the rows `recv_group` gave for this group's last two steps stay
        intact meanwhile."""
        start = self.groups[g].start
        slot = self._slots[g] = (self._slots[g] + 1) % SLOTS
        self._send(
            [
                ("step_half", (g, slot, list(actions[r.start - start : r.stop - start])))
                for r in (parts[g] for parts in self._parts)
            ]
        )

    def recv_group(self, g: int, copy: bool = True) -> tuple[TensorDictBase, TensorDictBase]:
        """Wait for group g's step (groups are received in the order sent): its rows' next
        observations, rewards and done flags (a copy, or with `copy=False` the shared rows
        themselves), and the shared reset rows, where the envs that were done hold their first
        observation. Shared rows stay intact until this group's third send from now."""
        self._recv()
        rows, slot = self.groups[g], self._slots[g]
        step = self._step_bufs[slot][rows]
        return (step.clone() if copy else step), self._reset_bufs[slot][rows]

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
        if self._local is not None:
            self._local.close()
        self._conns, self._procs, self._local = [], [], None
        super().close(raise_if_closed=False)
