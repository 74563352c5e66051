#!/usr/bin/env python3
"""docs/results/tagil (MsPacman): is the ghost that makes a state hard drawn in the frame the
difficulty head sees? Plays the synthetic MsPacman demonstrator (ALE, frameskip 4) and, at each
decision, looks for a ghost colour in a 10x12 px patch at each ghost's RAM position.

    scripts/mspacman_flicker.py --decisions 1500 --seed 0
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from gazebench.gaze.data import atari_synth

GHOST_RGB = set(atari_synth.MsPacmanDemonstrator.ghost_rgb)


def drawn(frame: np.ndarray, x: float, y: float) -> bool:
    x, y = int(round(x)), int(round(y))
    patch = frame[max(0, y - 6) : y + 6, max(0, x - 5) : x + 5].reshape(-1, 3)
    return bool({tuple(int(v) for v in c) for c in patch} & GHOST_RGB)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--decisions", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hard-d", type=float, default=0.71, help="d at which P(hard) is 1/2")
    args = ap.parse_args()
    demo = atari_synth.MsPacmanDemonstrator()
    env = atari_synth.make_raw_atari_env("mspacman", 4, 0.0, True)
    env.reset(seed=args.seed)
    ale, rng = env.unwrapped.ale, np.random.default_rng(args.seed)
    (hx0, hx1), (hy0, hy1) = demo.house_x, demo.house_y
    seen, flips, prev, hard, hard_drawn = np.zeros(4), 0, None, 0, 0
    for _ in range(args.decisions):
        frame, ram = ale.getScreenRGB(), ale.getRAM()
        decision = demo.decide(ram, frame, rng)
        gx = ram[demo.ghosts_x].astype(float) - 8.0
        gy = ram[demo.ghosts_y].astype(float) + 6.0
        pac = np.array([float(ram[demo.player_x]) - 8.0, float(ram[demo.player_y]) + 6.0])
        vis = np.array([drawn(frame, gx[g], gy[g]) for g in range(4)])
        seen += vis
        flips += 0 if prev is None else int((vis != prev).sum())
        prev = vis
        active = np.where(~((gx >= hx0) & (gx <= hx1) & (gy >= hy0) & (gy <= hy1)))[0]
        if decision.difficulty > args.hard_d and len(active):
            nearest = active[np.argmin(np.hypot(gx[active] - pac[0], gy[active] - pac[1]))]
            hard, hard_drawn = hard + 1, hard_drawn + int(vis[nearest])
        _, _, terminated, truncated, _ = env.step(decision.action)
        if terminated or truncated:
            env.reset()
    n = args.decisions
    print(json.dumps({
        "decisions": n,
        "ghost_drawn_share": [round(float(v) / n, 3) for v in seen],
        "visibility_flips_per_ghost_decision": round(flips / (4 * (n - 1)), 3),
        "hard_like_states": hard,
        "nearest_active_ghost_drawn": hard_drawn,
    }))  # fmt: skip


if __name__ == "__main__":
    main()
