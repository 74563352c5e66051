#!/usr/bin/env python3
"""docs/results/tagil: a T-Gaze run's difficulty head on its own training frames and on
validation: recall of the hard states, the ROC AUC of its hard-minus-easy logit, the share it
calls hard and the true share. A head that recalls its training hard states but not
validation's has memorised them.

    scripts/difficulty_head_recall.py runs/train-gaze/<a gaze_model=tgaze run> [...]
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from omegaconf import OmegaConf

from gazebench.gaze.models import from_checkpoint
from gazebench.gaze.train import _forward, atari_inputs, hard_auc
from gazebench.tasks.train_gaze import _atari_data


def head_recall(run_dir: str, batch: int = 64) -> dict[str, dict[str, float]]:
    cfg = OmegaConf.load(f"{run_dir}/config.yaml")  # the config as the run used it
    data, _ = _atari_data(cfg)
    model = from_checkpoint(f"{run_dir}/gaze.pt", kind="atari")
    if not model.has_difficulty:
        raise SystemExit(f"{run_dir}: its gaze model has no difficulty head (not tgaze)")
    out = {}
    for name, rows in (("train", data.train_rows), ("val", data.val_rows)):
        margins = []
        with torch.no_grad():
            for s in range(0, len(rows), batch):
                _, logits, _ = _forward(model, atari_inputs(data.arrays, rows[s : s + batch]))
                margins.append((logits[:, 1] - logits[:, 0]).numpy())
        margin, hard = np.concatenate(margins), data.hard[rows]
        called = margin > 0  # argmax of the two logits, as the run scores it
        out[name] = {
            "recall": round(float((called & hard).sum() / max(int(hard.sum()), 1)), 3),
            "auc": round(hard_auc(hard, margin), 3),
            "predicted_hard": round(float(called.mean()), 3),
            "true_hard": round(float(hard.mean()), 3),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="train-gaze run dirs of gaze_model=tgaze")
    args = ap.parse_args()
    torch.set_num_threads(1)
    for run in args.runs:
        print(json.dumps({"run": run, **head_recall(run)}))


if __name__ == "__main__":
    main()
