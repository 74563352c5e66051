#!/usr/bin/env python3
"""docs/results/learning: held-out success of the default `gazebench train ppo` against frames.

Trains `--seeds` runs of the default config (plus any overrides), keeps a checkpoint every
`--eval-every` frames, evaluates each on the same `--episodes` held-out test episodes, and
scores uniform random and the greedy oracle on those same episodes. Then it writes a PNG
(mean over seeds with a 95% t-interval band, each seed thin, random and oracle lines), a JSON
of every number, and README.md beside them.

Resumable: a seed whose newest run stopped early is resumed from its latest checkpoint
(`resume=`, a new run dir, as every resume), and evals already written are not redone.

    scripts/learning_results.py --seeds 0 1 2 --frames 100000 --jobs 2
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GAZEBENCH = [sys.executable, "-m", "gazebench.cli"]


def sh(args: list[str], log: Path) -> str:
    """Run a gazebench command; return its last stdout line (run_dir=...)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as f:
        p = subprocess.run(args, stdout=subprocess.PIPE, stderr=f, text=True, cwd=ROOT)
    if p.returncode:
        raise SystemExit(f"failed ({p.returncode}): {' '.join(args)}; see {log}")
    return p.stdout.strip().splitlines()[-1]


def runs_of(runs_dir: Path, name: str) -> list[Path]:
    """Run dirs of train-ppo named `name`, oldest first (names end in _<name>)."""
    base = runs_dir / "train-ppo"
    return sorted(p for p in base.glob(f"*_{name}") if p.is_dir()) if base.exists() else []


def checkpoints(run_dirs: list[Path], frames_per_update: int) -> dict[int, Path]:
    """frames -> checkpoint file (update_<n>.pt holds n updates), over a resume chain."""
    out: dict[int, Path] = {}
    for d in run_dirs:
        for f in sorted((d / "checkpoints").glob("update_*.pt")):
            out[int(re.fullmatch(r"update_(\d+)\.pt", f.name).group(1)) * frames_per_update] = f
    return out


def train_seed(args, seed: int, threads: int) -> list[Path]:
    name = f"learning-s{seed}"
    fpu = args.num_envs * args.rollout_steps
    every = max(1, args.eval_every // fpu)
    common = [
        f"name={name}",
        f"seed={seed}",
        f"paths.runs_dir={args.work / 'runs'}",
        f"train.total_frames={args.frames}",
        f"train.checkpoint_every_updates={every}",
        "train.keep_checkpoints=100000",
        f"train.threads={threads}",
        "train.progress=false",
        *args.overrides,
    ]
    log = args.work / "logs" / f"{name}.log"
    while True:
        chain = runs_of(args.work / "runs", name)
        done = [d for d in chain if (d / "summary.json").exists()]
        if done and json.loads((done[-1] / "summary.json").read_text())["frames"] >= args.frames:
            return chain
        resumable = [d for d in chain if (d / "checkpoints" / "latest.pt").exists()]
        extra = [f"resume={resumable[-1]}"] if resumable else []
        print(f"train seed {seed}: {'resume ' + str(resumable[-1]) if resumable else 'start'}")
        sh([*GAZEBENCH, "train-ppo", *common, *extra], log)


def eval_checkpoint(args, seed: int, frames: int, ckpt: Path, baselines: bool) -> dict:
    out = args.work / "evals" / f"s{seed}_{frames:08d}{'_baselines' if baselines else ''}.json"
    if out.exists():
        return json.loads(out.read_text())
    line = sh(
        [
            *GAZEBENCH,
            "eval",
            f"checkpoint={ckpt}",
            f"episodes={args.episodes}",
            "split=test",
            f"seed={args.eval_seed}",
            f"baselines={'true' if baselines else 'false'}",
            f"paths.runs_dir={args.work / 'runs'}",
            "threads=1",
        ],
        args.work / "logs" / "eval.log",
    )
    run_dir = Path(line.removeprefix("run_dir="))
    metrics = json.loads((run_dir / "summary.json").read_text())["metrics"]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"checkpoint": str(ckpt), "frames": frames, "metrics": metrics}))
    return json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--eval-every", type=int, default=20_000)
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--eval-seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2, help="seeds trained at a time")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "results" / "learning")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "learning")
    ap.add_argument("--num-envs", type=int, default=None, help="read from the config if unset")
    ap.add_argument("--rollout-steps", type=int, default=None)
    ap.add_argument(
        "--no-train",
        action="store_true",
        help="evaluate the checkpoints written so far without training (a run still going, or "
        "one a session's end stopped); results.json then says how far training had got",
    )
    ap.add_argument(
        "--merge",
        type=Path,
        nargs="+",
        default=[],
        help="results.json files of earlier runs of this script (other seeds, same frames, "
        "episodes and eval seed) to table and plot with these seeds",
    )
    ap.add_argument("overrides", nargs="*", help="train-ppo overrides (default: none)")
    args = ap.parse_args()
    args.work = args.work.resolve()
    if args.num_envs is None or args.rollout_steps is None:
        from hydra import compose, initialize_config_dir

        with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
            cfg = compose("train_ppo", overrides=list(args.overrides))
        args.num_envs = args.num_envs or int(cfg.env.num_envs)
        args.rollout_steps = args.rollout_steps or int(cfg.algo.rollout_steps)

    threads = max(1, (os.cpu_count() or 1) // args.jobs)
    if args.no_train:
        chains = {s: runs_of(args.work / "runs", f"learning-s{s}") for s in args.seeds}
        missing = [s for s, chain in chains.items() if not chain]
        if missing:
            raise SystemExit(f"--no-train: no runs of seeds {missing} under {args.work / 'runs'}")
    else:
        with ThreadPoolExecutor(args.jobs) as pool:
            chains = dict(
                zip(
                    args.seeds,
                    pool.map(lambda s: train_seed(args, s, threads), args.seeds),
                    strict=True,
                )
            )

    curve: dict[int, dict[int, float]] = {}  # frames -> seed -> success
    final: dict[int, dict] = {}
    for seed, chain in chains.items():
        ckpts = checkpoints(chain, args.num_envs * args.rollout_steps)
        if not ckpts:
            raise SystemExit(f"seed {seed}: no checkpoints yet in {chain[-1]}")
        last = max(ckpts)
        for frames, ckpt in sorted(ckpts.items()):  # written every ~eval_every frames
            ev = eval_checkpoint(args, seed, frames, ckpt, baselines=frames == last)
            curve.setdefault(frames, {})[seed] = ev["metrics"]["eval/success_rate"]
            if frames == last:
                final[seed] = ev["metrics"]
    # each seed's training threads, from its newest run's config (this process's own torch
    # thread count says nothing about the runs)
    from omegaconf import OmegaConf

    args.train_threads = {
        seed: int(OmegaConf.load(chain[-1] / "config.yaml").train.threads)
        for seed, chain in chains.items()
    }
    # the commits that trained each seed (a resumed chain may span several); "commit" below
    # is this script's, which only tables and plots
    args.train_commits = {seed: train_commits(chain) for seed, chain in chains.items()}
    args.merged = []
    for path in args.merge:
        merge_results(args, path, curve, final)
    write_outputs(args, curve, final)


def train_commits(chain: list[Path]) -> list[str]:
    """Short git commits of a seed's runs, oldest first, from their summary.json (a run that a
    session's end stopped has none yet, and is left out)."""
    out: list[str] = []
    for d in chain:
        f = d / "summary.json"
        commit = json.loads(f.read_text()).get("git_commit") if f.exists() else None
        if commit and commit[:7] not in out:
            out.append(commit[:7])
    return out


def merge_results(args, path: Path, curve: dict[int, dict[int, float]], final: dict) -> None:
    """Add the seeds of an earlier results.json to `curve` and `final` (and args.seeds)."""
    other = json.loads(Path(path).read_text())
    for key, mine in (
        ("frames", args.frames),
        ("episodes", args.episodes),
        ("eval_seed", args.eval_seed),
        ("overrides", args.overrides),
    ):
        theirs = other.get(key, 0 if key == "eval_seed" else None)  # eval seed 0 before it was kept
        if theirs != mine:
            raise SystemExit(f"--merge {path}: its {key} is {theirs!r}, this run's {mine!r}")
    seeds = [int(s) for s in other["seeds"]]
    clash = sorted(set(seeds) & set(args.seeds))
    if clash:
        raise SystemExit(f"--merge {path}: seeds {clash} are already in this result")
    for frames, by_seed in other["curve"].items():
        for seed, value in by_seed.items():
            curve.setdefault(int(frames), {})[int(seed)] = float(value)
    final.update({int(s): m for s, m in other["final"].items()})
    args.seeds = sorted([*args.seeds, *seeds])
    args.train_threads.update({int(s): t for s, t in other.get("train_threads", {}).items()})
    args.train_commits.update({int(s): c for s, c in other.get("train_commits", {}).items()})
    args.merged.append(
        {
            "path": str(path),
            "seeds": seeds,
            "commit": other.get("commit"),
            "machine": other.get("machine"),
        }
    )


def write_outputs(args, curve: dict[int, dict[int, float]], final: dict[int, dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from gazebench.algos.stats import t_interval
    from gazebench.runtime.machine import cpu_text, machine_info

    args.out.mkdir(parents=True, exist_ok=True)
    xs = sorted(f for f in curve if len(curve[f]) == len(args.seeds))
    stats_ = [t_interval(list(curve[f].values())) for f in xs]
    rand = [final[s]["eval_random/success_rate"] for s in args.seeds]
    oracle = [final[s]["eval_oracle/success_rate"] for s in args.seeds]
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for s in args.seeds:
        ax.plot(xs, [curve[f][s] for f in xs], color="tab:blue", alpha=0.3, lw=1)
    means = [m for m, _, _ in stats_]
    ax.plot(
        xs,
        means,
        color="tab:blue",
        lw=2,
        label=f"PPO, mean of {len(args.seeds)} seed" + ("s" if len(args.seeds) > 1 else ""),
    )
    if len(args.seeds) > 1:
        ax.fill_between(
            xs,
            [lo for _, lo, _ in stats_],
            [hi for _, _, hi in stats_],
            color="tab:blue",
            alpha=0.15,
            label="95% t-interval",
        )
    ax.axhline(float(np.mean(rand)), color="tab:red", ls="--", label="uniform random")
    ax.axhline(float(np.mean(oracle)), color="tab:green", ls="--", label="greedy oracle")
    ax.axhline(0.5, color="grey", ls=":", lw=1)
    ax.set_xlabel("training frames")
    ax.set_ylabel(f"success rate, {args.episodes} held-out test episodes")
    ax.set_ylim(0, 1.02)
    if xs and xs[-1] < args.frames:
        ax.set_title(
            f"partial: training had reached {xs[-1]:,} of {args.frames:,} frames", fontsize=9
        )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(args.out / "success_vs_frames.png", dpi=110)
    plt.close(fig)

    reach = next((f for f, m in zip(xs, means, strict=True) if m >= 0.5), None)
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    data = {
        "seeds": args.seeds,
        "frames": args.frames,
        "episodes": args.episodes,
        "eval_seed": args.eval_seed,
        "overrides": args.overrides,
        "merged": args.merged,  # seeds from earlier results: their commit and machine
        "curve": {str(f): {str(s): v for s, v in curve[f].items()} for f in xs},
        "final": {str(s): m for s, m in final.items()},
        "frames_to_0.5": reach,
        # with --no-train, the frames the slowest seed had trained when it was evaluated
        "trained_frames": xs[-1] if xs else 0,
        "partial": bool(xs) and xs[-1] < args.frames,
        "commit": commit,
        "machine": f"{cpu_text(machine_info())}, {os.cpu_count()} cores",
        "train_threads": {str(s): t for s, t in args.train_threads.items()},
        "train_commits": {str(s): c for s, c in args.train_commits.items()},
    }
    (args.out / "results.json").write_text(json.dumps(data, indent=2, sort_keys=True))
    print(json.dumps({k: data[k] for k in ("frames_to_0.5", "commit", "machine")}))


if __name__ == "__main__":
    main()
