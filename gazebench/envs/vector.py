"""A TorchRL env that steps N Gymnasium image envs in one process, as one batch.

One tensordict per step for all N envs (instead of one per env plus a stack) keeps TorchRL's
per-step overhead small, which matters on a 2-core machine where rendering and learning
share the CPU (TorchRL's per-step cost is paid per tensordict, not per env). Several of these can be put in a
ParallelEnv for worker processes.

Per-episode measures (return, success, SPL, soft-SPL, collisions, coverage) are computed here
from the env's info and written as `episode_*` entries, valid where `done` is set.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from gazebench.envs.measures import EPISODE_KEYS, EpisodeTracker

EnvFactory = Callable[[], gym.Env]
# Info entries passed through to the tensordict, with their dtype.
INFO_KEYS: dict[str, torch.dtype] = {
    "success": torch.bool,
    "collided": torch.bool,
    "distance_m": torch.float32,
    "visible_fraction": torch.float32,
}


def privileged_observations(
    envs: Sequence[gym.Env], infos: Sequence[dict], with_mask: bool, with_segmentation: bool
) -> dict[str, torch.Tensor]:
    """The privileged entries of a batch of observations: `target_mask` (B, H, W) bool from
    the infos, and `segmentation` (B, H, W) int32, each pixel's part kind (gaze=observer).
    The vector envs and eval's loop build them here, the same way."""
    out: dict[str, torch.Tensor] = {}
    if with_mask:
        out["target_mask"] = torch.from_numpy(
            np.stack([info["target_mask"] for info in infos]).astype(bool)
        )
    if with_segmentation:
        from gazebench.envs.part_kinds import part_kind_map

        out["segmentation"] = torch.from_numpy(
            np.stack([part_kind_map(e) for e in envs]).astype(np.int32)
        )
    return out


def merge_states(states: Sequence[dict]) -> dict:
    """One `InProcessVectorEnv.get_state()` of the envs of several, in order."""
    if len(states) == 1:
        return states[0]
    return {
        "envs": [e for st in states for e in st["envs"]],
        "trackers": [t for st in states for t in st["trackers"]],
        "seeds": [x for st in states for x in st["seeds"]],
        "last_obs": np.concatenate([st["last_obs"] for st in states]),
        "last_info": [i for st in states for i in st["last_info"]],
    }


def take_rows(state: dict, rows: slice) -> dict:
    """The state of envs `rows` of a `get_state()`."""
    return {k: state[k][rows] for k in ("envs", "trackers", "seeds", "last_obs", "last_info")}


def as_row_state(state: dict) -> dict:
    """A state of all envs in row order, also from a checkpoint of a worker pool before its
    state was one (`{"workers": [state of worker 0, ...]}`, each its contiguous rows)."""
    return merge_states(state["workers"]) if "workers" in state else state


class InProcessVectorEnv(EnvBase):
    """N envs in this process, batch_size [N]. Observations are uint8 HxWx3 `pixels`."""

    def __init__(
        self,
        env_fns: Sequence[EnvFactory],
        with_mask: bool = False,
        with_segmentation: bool = False,
        device: str | torch.device = "cpu",
    ):
        self.envs = [fn() for fn in env_fns]
        n = len(self.envs)
        super().__init__(device=device, batch_size=torch.Size([n]))
        first = self.envs[0]
        obs_space = first.observation_space
        if not isinstance(obs_space, gym.spaces.Box) or obs_space.dtype != np.uint8:
            raise TypeError("InProcessVectorEnv needs a uint8 image Box observation space")
        if not isinstance(first.action_space, gym.spaces.Discrete):
            raise TypeError("InProcessVectorEnv needs a Discrete action space")
        self.num_envs, self.with_mask, self.with_segmentation = n, with_mask, with_segmentation
        h, w, c = obs_space.shape
        obs = {"pixels": Bounded(0, 255, shape=(n, h, w, c), dtype=torch.uint8, device=device)}
        for key, dtype in INFO_KEYS.items():
            obs[key] = Unbounded(shape=(n,), dtype=dtype, device=device)
        for key in EPISODE_KEYS:
            obs[f"episode_{key}"] = Unbounded(shape=(n,), dtype=torch.float32, device=device)
        if with_mask:
            obs["target_mask"] = Unbounded(shape=(n, h, w), dtype=torch.bool, device=device)
        if with_segmentation:  # privileged part kind per pixel (gaze=observer)
            obs["segmentation"] = Unbounded(shape=(n, h, w), dtype=torch.int32, device=device)
        self.observation_spec = Composite(obs, shape=(n,))
        self.action_spec = Categorical(int(first.action_space.n), shape=(n,), device=device)
        self.reward_spec = Unbounded(shape=(n, 1), dtype=torch.float32, device=device)
        self._trackers = [EpisodeTracker() for _ in range(n)]
        self._seeds: list[int | None] = [None] * n
        self._last_obs = np.zeros((n, h, w, c), dtype=np.uint8)
        self._last_info: list[dict] = [{} for _ in range(n)]
        self._pending_state: dict | None = None
        self.is_closed = False  # EnvBase starts "closed": open, so a collector closes the envs

    # -- TorchRL API ---------------------------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        base = 0 if seed is None else int(seed)
        self._seeds = [base + i for i in range(self.num_envs)]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        if self._pending_state is not None:
            self._restore(self._pending_state)
            self._pending_state = None
            return self._observation(list(range(self.num_envs)), fresh=True)
        mask = None
        if tensordict is not None and "_reset" in tensordict.keys():
            mask = tensordict["_reset"].reshape(self.num_envs).cpu().numpy()
        idx = [i for i in range(self.num_envs) if mask is None or mask[i]]
        for i in idx:
            obs, info = self.envs[i].reset(seed=self._seeds[i])
            self._seeds[i] = None  # later resets continue the env's own RNG stream
            self._last_obs[i] = obs
            self._last_info[i] = info
            self._trackers[i].start(info)
        return self._observation(list(range(self.num_envs)), fresh=True)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        actions = tensordict["action"].reshape(self.num_envs).cpu().numpy()
        n = self.num_envs
        reward = np.zeros((n, 1), dtype=np.float32)
        terminated = np.zeros((n, 1), dtype=bool)
        truncated = np.zeros((n, 1), dtype=bool)
        episode = {k: np.zeros(n, dtype=np.float32) for k in EPISODE_KEYS}
        for i, env in enumerate(self.envs):
            obs, r, term, trunc, info = env.step(int(actions[i]))
            self._last_obs[i] = obs
            self._last_info[i] = info
            reward[i, 0], terminated[i, 0], truncated[i, 0] = r, term, trunc
            tracker = self._trackers[i]
            tracker.step(r, info)
            if term or trunc:
                for k, v in tracker.finish(info).items():
                    episode[k][i] = v
        out = self._observation(list(range(n)), fresh=False)
        for k, v in episode.items():
            out[f"episode_{k}"] = torch.from_numpy(v)
        out["reward"] = torch.from_numpy(reward)
        out["terminated"] = torch.from_numpy(terminated)
        out["truncated"] = torch.from_numpy(truncated)
        out["done"] = torch.from_numpy(terminated | truncated)
        return out

    def _observation(self, idx: list[int], fresh: bool) -> TensorDict:
        n = self.num_envs
        data: dict[str, torch.Tensor] = {"pixels": torch.from_numpy(self._last_obs.copy())}
        for key, dtype in INFO_KEYS.items():
            vals = [self._last_info[i].get(key, 0) for i in range(n)]
            data[key] = torch.tensor(vals, dtype=dtype)
        data.update(
            privileged_observations(
                self.envs, self._last_info, self.with_mask, self.with_segmentation
            )
        )
        if fresh:
            for k in EPISODE_KEYS:
                data[f"episode_{k}"] = torch.zeros(n, dtype=torch.float32)
            data["done"] = torch.zeros(n, 1, dtype=torch.bool)
            data["terminated"] = torch.zeros(n, 1, dtype=torch.bool)
            data["truncated"] = torch.zeros(n, 1, dtype=torch.bool)
        return TensorDict(data, batch_size=[n], device=self.device)

    # -- the raw batched calls, for an env worker process ---------------------------------------
    # TorchRL's step()/reset() wrap these with spec checks and `next` bookkeeping, which the
    # worker pool (envs/subproc.py) does once in the main process instead.
    def step_raw(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The batch's next observations, rewards and done flags for `tensordict["action"]`."""
        return self._step(tensordict)

    def reset_raw(self, tensordict: TensorDictBase | None = None) -> TensorDictBase:
        """Reset every env, or those `tensordict["_reset"]` marks; the batch's observations."""
        return self._reset(tensordict)

    def seed_raw(self, seed: int | None) -> None:
        """Seed env i with `seed + i` at its next reset."""
        self._set_seed(seed)

    # -- exact resume --------------------------------------------------------------------------
    def get_state(self) -> dict:
        """Everything needed to continue every episode exactly where it is."""
        if not all(hasattr(e.unwrapped, "get_state") for e in self.envs):
            raise TypeError("exact resume needs envs with get_state()/set_state()")
        return {
            "envs": [e.unwrapped.get_state() for e in self.envs],
            "trackers": [dataclasses.asdict(t) for t in self._trackers],
            "seeds": list(self._seeds),
            "last_obs": self._last_obs.copy(),
            "last_info": copy.deepcopy(self._last_info),
        }

    def load_state(self, state: dict) -> None:
        """The next full reset() restores `state` instead of starting new episodes (a state of
        the same envs under any number of workers)."""
        self._pending_state = as_row_state(state)

    def _restore(self, state: dict) -> None:
        for env, s in zip(self.envs, state["envs"], strict=True):
            env.unwrapped.set_state(s)
        self._trackers = [EpisodeTracker(**copy.deepcopy(t)) for t in state["trackers"]]
        self._seeds = list(state["seeds"])
        self._last_obs[:] = state["last_obs"]
        self._last_info = copy.deepcopy(state["last_info"])

    def close(self, *, raise_if_closed: bool = True) -> None:
        if self.is_closed:
            return
        for env in self.envs:
            env.close()
        super().close(raise_if_closed=raise_if_closed)
