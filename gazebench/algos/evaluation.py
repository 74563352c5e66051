"""The eval loop: run a policy for N episodes over a few envs, batched, with the shared measures."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch
from tensordict import TensorDict

from gazebench.envs.measures import EPISODE_KEYS, EpisodeTracker
from gazebench.envs.vector import privileged_observations
from gazebench.gaze.provider import GazeTransform, gaze_iou

# The batch's observations as the policy network reads them (`pixels` (B, H, W, 3) uint8 and,
# with a gaze transform, `gaze` (B, 1, H, W) uint8), the batch's infos and env indices ->
# actions (B,). Learned policies read only the first.
PolicyFn = Callable[[TensorDict, list[dict], list[int]], torch.Tensor]
# (env index, episode id, obs, info, gaze heatmap or None)
FrameHook = Callable[[int, int, np.ndarray, dict, np.ndarray | None], None]


@dataclass
class EvalResult:
    episodes: list[dict[str, float]] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        eps = self.episodes
        n = len(eps)
        out = {"eval/episodes": float(n)}
        if not n:
            return out
        mean = {k: float(np.mean([e[k] for e in eps])) for k in EPISODE_KEYS}
        successes = [e for e in eps if e["success"] > 0]
        out.update(
            {
                "eval/success_rate": mean["success"],
                "eval/spl": mean["spl"],
                "eval/soft_spl": mean["soft_spl"],
                "eval/mean_steps_success": float(np.mean([e["length"] for e in successes]))
                if successes
                else float("nan"),
                "eval/episode_length": mean["length"],
                "eval/episode_reward": mean["return"],
                "eval/coverage": mean["coverage"],
                "eval/collisions_per_episode": mean["collisions"],
            }
        )
        if "gaze_iou" in eps[0]:
            out["eval/gaze_iou"] = float(np.mean([e["gaze_iou"] for e in eps]))
        if "blindness" in eps[0]:  # box observations: the share of steps with no box at all
            # a mean over episodes, like every eval measure (ablate's per-episode CIs use it)
            out["eval/blindness"] = float(np.mean([e["blindness"] for e in eps]))
        return out


def evaluate(
    envs: Sequence[gym.Env],
    policy: PolicyFn,
    episodes: int,
    seed: int,
    on_frame: FrameHook | None = None,
    gaze: GazeTransform | None = None,
    with_segmentation: bool = False,
) -> EvalResult:
    """Run `episodes` episodes split over `envs`; episode k always gets the same layout draw.

    Env i is reset with seed `seed + i` once and then continues its own RNG stream, so the set
    of episodes depends only on (seed, number of envs, episodes), never on the policy. Each
    episode records its layout_seed and shortest_path_m, so the runs of two policies can be
    matched episode by episode. With a gaze transform (training's, from
    `make_gaze_transform`), each batch gets its `gaze` entry from it, and each episode also
    reports `gaze_iou`: the mean IoU of the heatmap with the target mask, at the transform's
    threshold, over the steps where the target is visible (the gaze-object alignment).
    `with_segmentation` adds the env's `segmentation` to each batch (oracle_boxes reads it).
    A policy that sets a (B,) bool `blind` entry in the batch (box observations: no box at all)
    gets each episode's `blind_steps` counted.
    """
    n = len(envs)
    per_env = [episodes // n + (1 if i < episodes % n else 0) for i in range(n)]
    trackers = [EpisodeTracker() for _ in range(n)]
    done_count = [0] * n
    episode_id = [sum(per_env[:i]) for i in range(n)]
    obs: list = [None] * n
    infos: list = [None] * n
    ious: list[list[float]] = [[] for _ in range(n)]
    starts: list[dict[str, float]] = [{} for _ in range(n)]
    blind_steps: list[int | None] = [None] * n
    result = EvalResult()
    fresh = [True] * n
    for i, env in enumerate(envs):
        if per_env[i] > 0:
            obs[i], infos[i] = env.reset(seed=seed + i)
            trackers[i].start(infos[i])
            starts[i] = _episode_start(infos[i])
    active = [i for i in range(n) if per_env[i] > 0]
    while active:
        batch_infos = [infos[i] for i in active]
        td = TensorDict(
            {
                "pixels": torch.from_numpy(np.stack([obs[i] for i in active])),
                # an episode's first step (memory policies start their state there)
                "is_init": torch.tensor([fresh[i] for i in active]).reshape(-1, 1),
            },
            batch_size=[len(active)],
        )
        heat = None
        if gaze is None and with_segmentation:
            td.update(
                privileged_observations(
                    [envs[i] for i in active], batch_infos, False, with_segmentation=True
                )
            )
        if gaze is not None:
            td.update(
                privileged_observations(
                    [envs[i] for i in active],
                    batch_infos,
                    with_mask=True,
                    with_segmentation=gaze.source.needs_segmentation or with_segmentation,
                )
            )
            heat = gaze.annotate(td)
            masks = td["target_mask"]
            frame_iou = gaze_iou(heat, masks, gaze.threshold)
            for k, i in enumerate(active):
                if masks[k].any():
                    ious[i].append(float(frame_iou[k]))
        if on_frame is not None:
            for k, i in enumerate(active):
                on_frame(
                    i, episode_id[i], obs[i], infos[i], None if heat is None else heat[k].numpy()
                )
        actions = policy(td, batch_infos, active).cpu().numpy()
        blind = td.get("blind", None)
        if blind is not None:
            for k, i in enumerate(active):
                blind_steps[i] = (blind_steps[i] or 0) + int(blind[k])
        still = []
        for a, i in zip(actions, active, strict=True):
            obs[i], r, term, trunc, infos[i] = envs[i].step(int(a))
            fresh[i] = False
            trackers[i].step(r, infos[i])
            if term or trunc:
                episode = {
                    "episode": float(episode_id[i]),
                    **starts[i],
                    **trackers[i].finish(infos[i]),
                }
                if gaze is not None:
                    episode["gaze_iou"] = float(np.mean(ious[i])) if ious[i] else 0.0
                    ious[i] = []
                if blind_steps[i] is not None:
                    episode["blind_steps"] = float(blind_steps[i])
                    episode["blindness"] = blind_steps[i] / max(1.0, episode["length"])
                    blind_steps[i] = 0
                result.episodes.append(episode)
                done_count[i] += 1
                episode_id[i] += 1
                if done_count[i] >= per_env[i]:
                    continue
                obs[i], infos[i] = envs[i].reset()
                fresh[i] = True
                trackers[i].start(infos[i])
                starts[i] = _episode_start(infos[i])
            still.append(i)
        active = still
    result.episodes.sort(key=lambda e: e["episode"])
    return result


class RecurrentState:
    """Each eval env's recurrent state between its steps (the collector's job in training),
    for a PyTorch memory policy (`of(ac)`) or an exported one: `into` adds the carried state
    (zeros before an env's first step) to a batch, `keep` stores the next one. The policy
    itself zeroes it where `is_init` (a new episode)."""

    def __init__(self, keys: tuple[str, ...], size: int):
        self.keys, self.shape = tuple(keys), (1, int(size))
        self.states: dict[int, dict[str, torch.Tensor]] = {}

    @classmethod
    def of(cls, ac) -> RecurrentState:
        mem = ac.encoder[-1]
        rnn = mem.lstm if ac.memory == "lstm" else mem.gru
        return cls(ac.state_keys, int(rnn.hidden_size))

    def into(self, obs: TensorDict, idx: list[int]) -> TensorDict:
        obs = obs.copy()
        for key in self.keys:
            obs[key] = torch.stack(
                [self.states.get(i, {}).get(key, torch.zeros(self.shape)) for i in idx]
            )
        return obs

    def keep(self, nxt, idx: list[int]) -> None:
        """`nxt`: a mapping (a TensorDict or a dict) of each state key to its (B, ...) batch."""
        for k, i in enumerate(idx):
            self.states[i] = {key: nxt[key][k] for key in self.keys}


def _episode_start(info: dict) -> dict[str, float]:
    """What identifies an episode's draw: its layout and how far its start is from success."""
    return {k: float(info[k]) for k in ("layout_seed", "shortest_path_m") if k in info}


def random_policy(n_actions: int, seed: int) -> PolicyFn:
    """Uniform random actions from a generator of its own (the envs' RNG stays untouched)."""
    rng = np.random.default_rng(seed)

    def act(obs: TensorDict, infos: list[dict], idx: list[int]) -> torch.Tensor:
        return torch.from_numpy(rng.integers(0, n_actions, len(idx)))

    return act


def oracle_policy(envs: Sequence[gym.Env]) -> PolicyFn:
    """KitchenSearch's GreedyOracle, one per env: the shortest path, then face the target."""
    from gazebench.envs.kitchen.oracle import GreedyOracle

    oracles = [GreedyOracle(env) for env in envs]

    def act(obs: TensorDict, infos: list[dict], idx: list[int]) -> torch.Tensor:
        return torch.tensor([oracles[i].act(info) for info, i in zip(infos, idx, strict=True)])

    return act
