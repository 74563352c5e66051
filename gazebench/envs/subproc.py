"""N envs over W worker processes, stepped in parallel, results in shared memory.

Each worker runs an `InProcessVectorEnv` over its share of the envs and writes its step (or
reset) tensordict into a shared-memory tensordict that the main process reads; the pipe
carries only the command and a one-word reply. TorchRL's ParallelEnv does the same job with
far more per-step machinery, enough that on 2 cores it stepped KitchenSearch slower than one
process alone (`gazebench bench env` prints the 1-worker and the all-workers rates).

Rendering is single-threaded and CPU-bound, so W workers render W frames at once while the
main process waits; the policy forward then runs on the whole batch in the main process.
"""

from __future__ import annotations

import multiprocessing.connection
from collections.abc import Callable, Sequence
from typing import Any

import torch
import torch.multiprocessing as mp
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from gazebench.envs.vector import EnvFactory, InProcessVectorEnv

# What a dead worker's pipe raises on the parent's side (BrokenPipeError and
# ConnectionResetError are OSErrors).
_DEAD_PIPE = (EOFError, OSError)


class WorkerDied(RuntimeError):
    """An env worker process died (e.g. SIGKILL, the OOM killer). `restart()` replaces the
    pool; the caller restores a state it saved (`get_state`) and redoes the rollout."""


def _worker(
    conn: multiprocessing.connection.Connection,
    env_fns: Sequence[EnvFactory],
    kwargs: dict[str, Any],
    step_buf: TensorDictBase,
    reset_buf: TensorDictBase,
) -> None:
    torch.set_num_threads(1)  # the main process owns the torch threads
    env = InProcessVectorEnv(env_fns, **kwargs)
    try:
        while True:
            cmd, arg = conn.recv()
            if cmd == "step":  # arg: the actions as a list of ints
                td = step_buf.empty()
                td.set("action", torch.tensor(arg, dtype=torch.int64))
                step_buf.update_(env.step_raw(td))
                conn.send("ok")
            elif cmd == "reset":  # arg: None (every env) or a list of bools (which envs)
                td = None
                if arg is not None:
                    td = reset_buf.empty()
                    td.set("_reset", torch.tensor(arg, dtype=torch.bool).reshape(-1, 1))
                reset_buf.update_(env.reset_raw(td))
                conn.send("ok")
            elif cmd == "seed":
                env.seed_raw(arg)
                conn.send("ok")
            elif cmd == "get_state":
                conn.send(env.get_state())
            elif cmd == "load_state":
                env.load_state(arg)
                conn.send("ok")
            elif cmd == "close":
                break
    finally:
        env.close(raise_if_closed=False)
        conn.close()


class SubprocVectorEnv(EnvBase):
    """Like InProcessVectorEnv (same specs, outputs and exact-resume state), over workers."""

    def __init__(self, env_fns: Sequence[EnvFactory], workers: int, **kwargs: Any):
        n = len(env_fns)
        if workers < 1 or n % workers:
            raise ValueError(f"workers={workers} must divide the number of envs ({n})")
        # Specs from an unstarted copy in this process (KitchenSearch opens GL only on reset).
        proto = InProcessVectorEnv(env_fns, **kwargs)
        super().__init__(device="cpu", batch_size=torch.Size([n]))
        self.observation_spec = proto.observation_spec.clone()
        self.action_spec = proto.action_spec.clone()
        self.reward_spec = proto.reward_spec.clone()
        proto.close(raise_if_closed=False)
        self.num_envs, self.workers = n, workers
        per = n // workers
        self._slices = [slice(i * per, (i + 1) * per) for i in range(workers)]
        self._step_buf = self._step_template(proto, n).share_memory_()
        self._reset_buf = self._reset_template(proto, n).share_memory_()
        self._env_fns, self._kwargs = list(env_fns), kwargs
        self._conns: list[multiprocessing.connection.Connection] = []
        self._procs: list[Any] = []
        self._start()

    def _start(self) -> None:
        if mp.get_start_method(allow_none=True) not in (None, "spawn", "fork", "forkserver"):
            # A joblib worker (hydra/launcher=joblib) runs under loky's start method, which a
            # spawned child inherits in its preparation data and cannot set ("cannot find
            # context for 'loky'"): the workers must start under plain spawn.
            mp.set_start_method("spawn", force=True)
        ctx = mp.get_context("spawn")
        for s in self._slices:
            parent, child = ctx.Pipe()
            p = ctx.Process(
                target=_worker,
                args=(child, self._env_fns[s], self._kwargs, self._step_buf[s], self._reset_buf[s]),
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
        return td

    @staticmethod
    def _reset_template(proto: InProcessVectorEnv, n: int) -> TensorDictBase:
        td = proto.full_observation_spec.zero()
        td.update(proto.full_done_spec.zero())
        return td

    def _call(self, make: Callable[[int, slice], tuple[str, Any]]) -> list[Any]:
        i = 0  # the worker being talked to, for the message
        try:
            for i, s in enumerate(self._slices):
                self._conns[i].send(make(i, s))
            out = []
            for i, conn in enumerate(self._conns):  # noqa: B007 (i names the worker on failure)
                out.append(conn.recv())
            return out
        except _DEAD_PIPE as e:
            p = self._procs[i]
            raise WorkerDied(f"env worker {i} (pid {p.pid}) died (exit code {p.exitcode})") from e

    def _set_seed(self, seed: int | None) -> None:
        base = 0 if seed is None else int(seed)
        self._call(lambda i, s: ("seed", base + s.start))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(self.num_envs)

        # Plain lists through the pipe: a pickled tensor goes through torch's shared-memory
        # reduction (a new segment and a file descriptor per message), some 30 times the
        # cost of a short list's round trip (docs/results/bench).
        flags = None if mask is None else mask.tolist()
        self._call(lambda i, s: ("reset", None if flags is None else flags[s]))
        return self._reset_buf.clone()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict["action"].reshape(self.num_envs).tolist()
        self._call(lambda i, s: ("step", actions[s]))
        return self._step_buf.clone()

    def get_state(self) -> dict:
        return {"workers": self._call(lambda i, s: ("get_state", None))}

    def load_state(self, state: dict) -> None:
        parts = state["workers"]
        self._call(lambda i, s: ("load_state", parts[i]))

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
