#!/usr/bin/env python3
"""docs/results/tagil: can the hard-state cue be learned from the frames at all, so that it
transfers to held-out trials? Trains a classifier on difficulty alone (AGIL's encoder on the
frame stack T-Gaze sees, then a global max pool, which is translation-invariant, or the 7 x 7
flattened pool of T-Gaze's head) and prints its ROC AUC on the training and validation rows
after each epoch, as JSON lines. With the gaze task taken away, a falling validation AUC
while the training AUC rises is memorising, not a gaze/difficulty trade-off.

It also counts the hard *runs* of each split (maximal runs of consecutive hard decisions within
a trial): neighbouring frames of one run share their cue, so the runs, not the frames, are the
independent examples. For a synthetic set (dataset.root=null) `--encounters` replays the
demonstrator to count its ghost/ball encounters (runs of difficulty > 0.71, where a decision
is hard half the time) and the ROC AUC of the true difficulty, the ceiling of any head. For
MsPacman `--pixel-rule` scores a fixed rule with nothing learned: minus the distance, in the
160 x 210 colour frame, from Ms. Pac-Man's pixels to the nearest ghost-coloured pixel outside
the ghost house. If the rule ranks hard states well and the classifier does not, the cue is in
the pixels and the net fails to learn it from the data.

    scripts/difficulty_cue_probe.py runs/train-gaze/<a gaze_model=tgaze run> \
        [--trials 30] [--pool max|grid] [--epochs 12] [--encounters] [--pixel-rule]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile

import numpy as np
import torch
from omegaconf import OmegaConf
from torch import nn

from gazebench.gaze.models import AGIL_CHANNELS, agil_encoder
from gazebench.gaze.train import atari_inputs, hard_auc
from gazebench.tasks.train_gaze import _atari_data

# Difficulty at which the synthetic demonstrator's decision is hard half the time
# (gazebench/gaze/data/atari_synth.py: 30 + 42 d > 60 ms).
ENCOUNTER_DIFFICULTY = 0.71


def runs_of(flags: np.ndarray, trial: np.ndarray) -> int:
    """Maximal runs of True in `flags`, a run never crossing a change of `trial`."""
    flags = np.asarray(flags, dtype=bool)
    starts = flags.copy()
    starts[1:] &= ~flags[:-1] | (trial[1:] != trial[:-1])
    return int(starts.sum())


def hard_runs(data, rows: np.ndarray) -> int:
    rows = np.sort(rows)
    return runs_of(data.hard[rows], data.arrays.trial_id[rows])


class CueNet(nn.Module):
    """AGIL's encoder and a small head: `pool="max"` (global max over the 7 x 7 map) or
    `"grid"` (the map flattened, as T-Gaze's difficulty head with difficulty_grid=7)."""

    def __init__(self, in_frames: int, pool: str):
        super().__init__()
        self.encoder = agil_encoder(in_frames)
        self.pool = pool
        width = AGIL_CHANNELS * (49 if pool == "grid" else 1)
        self.head = nn.Sequential(nn.Linear(width, 64), nn.ReLU(), nn.Linear(64, 2))

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        fmap = self.encoder(frames)
        return self.head(fmap.flatten(1) if self.pool == "grid" else fmap.amax(dim=(2, 3)))


def margins(net: CueNet, frames: torch.Tensor, batch: int = 512) -> np.ndarray:
    net.eval()
    with torch.no_grad():
        out = torch.cat([net(frames[s : s + batch]) for s in range(0, len(frames), batch)])
    return (out[:, 1] - out[:, 0]).numpy()


def probe(
    cfg,
    pool: str = "max",
    epochs: int = 12,
    steps: int = 150,
    hard_weight: float = 10.0,
    seed: int = 0,
    batch: int = 64,
):
    """Yield one dict per epoch (epoch 0 is the untrained net) after a header dict."""
    data, info = _atari_data(cfg)
    tr, va = data.train_rows, data.val_rows
    yield {
        "trials": info["trials"],
        "hard_states": info["hard_states"],
        "hard_runs": {"train": hard_runs(data, tr), "val": hard_runs(data, va)},
    }
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    x_tr = atari_inputs(data.arrays, tr)["frames"]
    x_va = atari_inputs(data.arrays, va)["frames"]
    y_tr, y_va = data.hard[tr], data.hard[va]
    net = CueNet(x_tr.shape[1], pool)
    opt = torch.optim.Adam(net.parameters(), lr=1e-3)
    # Hard rows drawn hard_weight times as often: the class balance SMOTE's 10x aims at.
    p = np.where(y_tr, hard_weight, 1.0)
    p /= p.sum()
    target = torch.as_tensor(y_tr).long()
    for epoch in range(epochs + 1):
        if epoch:
            net.train()
            for _ in range(steps):
                idx = torch.as_tensor(rng.choice(len(tr), batch, p=p))
                loss = nn.functional.cross_entropy(net(x_tr[idx]), target[idx])
                opt.zero_grad()
                loss.backward()
                opt.step()
        yield {
            "epoch": epoch,
            "train_auc": round(hard_auc(y_tr, margins(net, x_tr)), 3),
            "val_auc": round(hard_auc(y_va, margins(net, x_va)), 3),
        }


def encounters(cfg) -> dict[str, object]:
    """Replay the synthetic set's demonstrator: encounters and the true difficulty's ROC AUC
    on each split (the same trials, frames and labels as the cached set: same seed, same
    bytes)."""
    from gazebench.gaze.data.atari_synth import write_synth_from_config

    data, info = _atari_data(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        synth = write_synth_from_config(tmp, cfg.dataset.synth, seed=int(cfg.dataset.synth.seed))
    out: dict[str, object] = {}
    for split, trial_ids in info["trials"].items():
        trials = [t for t in synth.trials if t.trial_id in set(trial_ids)]
        d = np.concatenate([t.difficulty for t in trials])
        hard = np.concatenate([t.hard for t in trials])
        trial = np.concatenate([np.full(len(t.difficulty), t.trial_id) for t in trials])
        out[split] = {
            "hard_decisions": int(hard.sum()),  # the cached set's hard states, if it matches
            "encounters": runs_of(d > ENCOUNTER_DIFFICULTY, trial),
            "difficulty_auc": round(hard_auc(hard, d), 3),
        }
    return out


def ghost_distance(frame: np.ndarray) -> float:
    """Pixels from Ms. Pac-Man's centre to the nearest ghost-coloured pixel outside the ghost
    house, in a (210, 160, 3) RGB frame; inf where either is not drawn (sprites flicker)."""
    from gazebench.gaze.data.atari_synth import MsPacmanDemonstrator as demo

    maze = frame[: demo.maze_rows]
    player = np.argwhere((maze == demo.player_rgb).all(-1))
    ghost = np.zeros(maze.shape[:2], dtype=bool)
    for rgb in demo.ghost_rgb:
        ghost |= (maze == rgb).all(-1)
    (x0, x1), (y0, y1) = demo.house_x, demo.house_y
    ghost[int(y0) : int(y1) + 1, int(x0) : int(x1) + 1] = False
    ghosts = np.argwhere(ghost)
    if not len(player) or not len(ghosts):
        return math.inf
    return float(np.min(np.linalg.norm(ghosts - player.mean(0), axis=1)))


def pixel_rule(cfg) -> dict[str, object]:
    """ROC AUC of -ghost_distance against the hard labels, per split (MsPacman only)."""
    from gazebench.gaze.data.atari_head import AtariHeadDataset

    _, info = _atari_data(cfg)
    if info["game"] != "MsPacman":
        raise SystemExit(f"--pixel-rule reads MsPacman frames; this run's game is {info['game']}")
    threshold = float(cfg.dataset.hard_threshold_ms)
    out: dict[str, object] = {}
    with AtariHeadDataset(info["root"], info["game"]) as ds:
        by_id = {t.trial_id: t for t in ds.trials}
        for split, trial_ids in info["trials"].items():
            score, hard = [], []
            for tid in trial_ids:
                trial = by_id[tid]
                labels = ds.read_labels(trial)
                for row, frame in ds.iter_frames(trial, labels):
                    score.append(-ghost_distance(frame))
                    hard.append(labels.duration_ms[row] > threshold)
            score_arr = np.nan_to_num(np.array(score), neginf=-1e6)
            out[split] = {
                "frames": len(hard),
                "rule_auc": round(hard_auc(np.array(hard), score_arr), 3),
            }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a train-gaze run dir (its config.yaml names the data)")
    ap.add_argument("--trials", type=int, default=None, help="dataset.synth.trials instead")
    ap.add_argument("--pool", choices=("max", "grid"), default="max")
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--steps", type=int, default=150, help="minibatches of 64 an epoch")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--encounters", action="store_true")
    ap.add_argument("--pixel-rule", action="store_true", help="MsPacman: score the fixed rule")
    ap.add_argument("--no-probe", action="store_true", help="skip the classifier")
    args = ap.parse_args()
    torch.set_num_threads(1)
    cfg = OmegaConf.load(f"{args.run}/config.yaml")
    if args.trials is not None:
        cfg.dataset.synth.trials = args.trials
    if args.encounters:
        if cfg.dataset.root is not None:
            raise SystemExit("--encounters replays a synthetic set; this run's data is real")
        print(json.dumps({"encounters": encounters(cfg)}), flush=True)
    if args.pixel_rule:
        print(json.dumps({"pixel_rule": pixel_rule(cfg)}), flush=True)
    if args.no_probe:
        return
    for row in probe(cfg, args.pool, args.epochs, args.steps, seed=args.seed):
        print(json.dumps({"pool": args.pool, **row}), flush=True)


if __name__ == "__main__":
    main()
