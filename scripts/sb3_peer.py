#!/usr/bin/env python3
"""The trusted peer on the same work: SB3 PPO (CnnPolicy) trained on the default train-ppo
config (same env, curriculum, reward, number of envs, rollout, minibatch, epochs and
learning rate), then scored on the same held-out episodes as `gazebench eval` scores ours.

    scripts/sb3_peer.py --seed 0 --frames 100000 [train-ppo overrides]

Writes <work>/sb3_s<seed>.zip (skipped when present) and <work>/sb3_s<seed>_eval.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--eval-seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "results" / "sb3")
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args()

    import torch
    import torch._dynamo  # noqa: F401  (before the first MuJoCo EGL context)
    from hydra import compose, initialize_config_dir
    from omegaconf import open_dict
    from stable_baselines3 import PPO

    from gazebench.algos.evaluation import evaluate
    from gazebench.bench.suites import sb3_ppo
    from gazebench.envs.factory import env_kwargs, make_single_env, reward_config
    from gazebench.runtime.machine import machine_info

    torch.set_num_threads(args.threads)
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("train_ppo", overrides=[f"seed={args.seed}", *args.overrides])
        eval_envs = int(compose("eval").num_envs)
    args.work.mkdir(parents=True, exist_ok=True)
    zip_path = args.work / f"sb3_s{args.seed}.zip"
    wall = None
    if not zip_path.exists():
        model = sb3_ppo(cfg, total_frames=args.frames)
        start = time.perf_counter()
        model.learn(total_timesteps=args.frames)
        wall = time.perf_counter() - start
        model.save(zip_path)
        model.get_env().close()
    model = PPO.load(zip_path, device="cpu")

    # The eval task's episodes: its env (the trained one on the test split, no curriculum),
    # min(eval's num_envs, episodes) envs, the same seed.
    with open_dict(cfg):
        cfg.env.split = "test"
        cfg.env.curriculum_start_m = None
    n = min(eval_envs, args.episodes)
    envs = [make_single_env(env_kwargs(cfg.env), reward_config(cfg.reward)) for _ in range(n)]

    def policy(obs, infos, idx):
        action, _ = model.predict(obs["pixels"].numpy(), deterministic=False)
        return torch.as_tensor(action)

    result = evaluate(envs, policy, args.episodes, seed=args.eval_seed)
    for e in envs:
        e.close()
    out = {
        "seed": args.seed,
        "frames": args.frames,
        "train_wall_s": wall,
        "metrics": result.summary(),
        "episodes": result.episodes,
        "overrides": args.overrides,
        "machine": machine_info(),
    }
    (args.work / f"sb3_s{args.seed}_eval.json").write_text(json.dumps(out, indent=1))
    print(json.dumps({"seed": args.seed, "success_rate": out["metrics"]["eval/success_rate"]}))


if __name__ == "__main__":
    main()
