"""Throughput probes: raw MuJoCo render rate vs. full env.step rate, in one process.

``speed_report`` is the fair comparison: it times env.step on random actions and the
raw path (update scene + render + read RGB) on exactly the camera poses those steps
visited, interleaved in small chunks so a change in machine load hits both alike.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from .env import KitchenSearchEnv


def _ready(env: gym.Env) -> KitchenSearchEnv:
    e = env.unwrapped
    if e.layout is None:
        e.reset(seed=0)
    return e


def raw_render_rate(env: gym.Env, n: int = 400) -> float:
    """Frames/s of the raw path on the env's current layout: update scene, render, read RGB.

    The camera visits the 8 headings of the current cell (pose changes are not timed).
    The env's pose is restored afterwards.
    """
    e = _ready(env)
    r = e.renderer
    x, y = e.layout.nav.cell_centre(e.cell)
    per_heading = max(1, n // 8)
    elapsed = 0.0
    for h in range(8):
        r.set_camera(x, y, 45.0 * h, e.pitch_deg)
        t0 = time.perf_counter()
        for _ in range(per_heading):
            r.render_rgb()
        elapsed += time.perf_counter() - t0
    r.set_camera(x, y, e.yaw_deg, e.pitch_deg)
    return 8 * per_heading / elapsed


def env_step_rate(env: gym.Env, n: int = 400, seed: int = 0) -> float:
    """Steps/s of env.step with uniformly random actions (resets are not timed)."""
    e = _ready(env)
    rng = np.random.default_rng(seed)
    elapsed = 0.0
    for a in rng.integers(e.action_space.n, size=n):
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = e.step(int(a))
        elapsed += time.perf_counter() - t0
        if terminated or truncated:
            e.reset()
    return n / elapsed


def speed_report(env: gym.Env, n: int = 400, seed: int = 0, chunk: int = 20) -> dict[str, float]:
    """``{"raw_fps", "step_fps", "ratio"}`` for env.step vs. the raw render of the same poses.

    Each chunk runs ``chunk`` random-action steps (timed one by one), then renders the
    raw RGB frame at each pose those steps ended in. Resets and pose changes are untimed.
    """
    e = _ready(env)
    rng = np.random.default_rng(seed)
    r = e.renderer
    step_s = raw_s = 0.0
    done = 0
    while done < n:
        poses = []
        for a in rng.integers(e.action_space.n, size=min(chunk, n - done)):
            t0 = time.perf_counter()
            _, _, terminated, truncated, info = e.step(int(a))
            step_s += time.perf_counter() - t0
            x, y = (float(v) for v in info["position"])
            poses.append((x, y, info["yaw_deg"], info["pitch_deg"]))
            if terminated or truncated:
                break
        for pose in poses:
            r.set_camera(*pose)
            t0 = time.perf_counter()
            r.render_rgb()
            raw_s += time.perf_counter() - t0
        done += len(poses)
        if terminated or truncated:
            e.reset()
    raw_fps, step_fps = done / raw_s, done / step_s
    return {"raw_fps": raw_fps, "step_fps": step_fps, "ratio": step_fps / raw_fps}
