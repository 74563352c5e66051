"""Reward presets for KitchenSearch.

A reward is a callable ``reward(prev, cur) -> float`` on two consecutive
:class:`StepState` s, with ``reset()`` called by the env at every episode start.
Every weight is a constructor argument so Hydra can instantiate a preset from config
(``_target_: gazebench.envs.kitchen.rewards.GazeSearchReward``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class StepState:
    """What a reward may look at after one step (or at reset, with steps=0)."""

    success: bool  # the episode is a success at this step
    distance_m: float  # floor-plane distance from the agent to the target centre
    visible_fraction: float  # target pixels / all pixels in this frame
    collided: bool = False  # the last move was blocked
    repeated_blocked: bool = False  # ... by the same action as the step before, also blocked
    steps: int = 0
    max_steps: int = 200
    success_distance_m: float = 1.5
    success_visible_fraction: float = 0.05
    stopped: bool = False  # the agent chose STOP
    geodesic_m: float = 0.0  # privileged: grid distance to the nearest success cell


def visibility_score(state: StepState) -> float:
    """How well the target is seen, in [0, 1]: coverage relative to the success
    threshold (capped at 1) times a closeness factor that is 1 at distance 0 and
    1 / (1 + success_distance_m) at the success distance or beyond."""
    coverage = min(1.0, state.visible_fraction / state.success_visible_fraction)
    closeness = (1.0 + max(0.0, state.success_distance_m - state.distance_m)) / (
        1.0 + state.success_distance_m
    )
    return coverage * closeness


def geodesic_potential_gain(prev: StepState, cur: StepState, gamma: float) -> float:
    """γ·Φ(cur) − Φ(prev) for Φ = −geodesic distance (metres); 0 where either is unreachable.
    At a terminal step Φ(cur) counts as 0, as the shaping theorem needs for episodic tasks."""
    if not (math.isfinite(prev.geodesic_m) and math.isfinite(cur.geodesic_m)):
        return 0.0
    phi_cur = 0.0 if cur.success else -cur.geodesic_m
    return gamma * phi_cur + prev.geodesic_m


class GazeSearchReward:
    """The seed's shaping: step penalty, collision penalties, visibility progress, success bonus.

    The visibility term pays ``visibility_scale * (score - best score so far)`` only when the
    score beats the episode's best, so looking away and back earns nothing: the total
    visibility reward of an episode is at most ``visibility_scale``.

    ``geodesic_shaping`` > 0 adds potential-based shaping F = γ·Φ(s') − Φ(s) with
    Φ = −(geodesic distance to the nearest success cell), which leaves the optimal policy
    unchanged (Ng, Harada & Russell 1999) and is of the kind of Habitat's PointNav reward. It
    reads privileged state (the map), so it is off in the seed's preset. shaping_gamma defaults
    to 1 (Habitat's plain difference): with γ < 1 and Φ ≤ 0, standing still far from the
    goal would earn (1 − γ)·distance every step.

    ``scale`` multiplies the whole reward. It leaves the optimal policy unchanged but sets
    the size of the value targets, which share the encoder's gradient (clipped to
    max_grad_norm) with the policy loss.
    """

    def __init__(
        self,
        step_penalty: float = -0.01,
        collision_penalty: float = -0.05,
        repeat_collision_penalty: float = -0.1,
        visibility_scale: float = 1.0,
        success_bonus: float = 10.0,
        scale: float = 1.0,
        geodesic_shaping: float = 0.0,
        shaping_gamma: float = 1.0,
    ) -> None:
        self.scale = float(scale)
        self.geodesic_shaping = float(geodesic_shaping)
        self.shaping_gamma = float(shaping_gamma)
        self.step_penalty = float(step_penalty)
        self.collision_penalty = float(collision_penalty)
        self.repeat_collision_penalty = float(repeat_collision_penalty)
        self.visibility_scale = float(visibility_scale)
        self.success_bonus = float(success_bonus)
        self.best_score = 0.0

    def reset(self) -> None:
        self.best_score = 0.0

    def __call__(self, prev: StepState, cur: StepState) -> float:
        r = self.step_penalty
        if cur.collided:
            # Bumping the same wall again is worse than bumping it once.
            r += self.repeat_collision_penalty if cur.repeated_blocked else self.collision_penalty
        # What was already visible at reset (prev of the first step) is not paid for.
        best = max(self.best_score, visibility_score(prev))
        score = visibility_score(cur)
        if score > best:
            r += self.visibility_scale * (score - best)
        self.best_score = max(best, score)
        if cur.success:
            r += self.success_bonus
        if self.geodesic_shaping:
            r += self.geodesic_shaping * geodesic_potential_gain(prev, cur, self.shaping_gamma)
        return float(self.scale * r)


# The old name, kept so that run configs written before the rename (which name it in
# `reward._target_`) still build.
Seed000Reward = GazeSearchReward


class PeekabotReward:
    """r = λg·goal + λc·collision + λh·haste + λp·proximity (Peek-a-bot, Eq. 2 terms).

    goal = 1 on success; collision = -1 on a blocked move; haste = -1 every step;
    proximity = prev distance - current distance, positive when getting nearer, as the
    paper's text describes it (its Eq. 2 prints the opposite sign, which would reward
    walking away).
    """

    def __init__(
        self,
        goal: float = 1.0,
        collision: float = 0.1,
        haste: float = 0.001,
        proximity: float = 0.001,
    ) -> None:
        self.goal = float(goal)
        self.collision = float(collision)
        self.haste = float(haste)
        self.proximity = float(proximity)

    def reset(self) -> None:
        """Stateless; present for the reward protocol."""

    def __call__(self, prev: StepState, cur: StepState) -> float:
        goal = 1.0 if cur.success else 0.0
        collision = -1.0 if cur.collided else 0.0
        haste = -1.0
        proximity = prev.distance_m - cur.distance_m
        return float(
            self.goal * goal
            + self.collision * collision
            + self.haste * haste
            + self.proximity * proximity
        )
