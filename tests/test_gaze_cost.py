"""`python -m gazebench.bench.gaze_cost --train-steps N`: the update alone, per variant."""

from __future__ import annotations

import re
import sys

import torch

from gazebench.bench import gaze_cost
from gazebench.gaze.models import FastHeatmap, to_checkpoint


def test_train_steps_times_the_three_update_variants(tmp_path, monkeypatch, capsys):
    pt = tmp_path / "fast_heatmap.pt"
    torch.save(to_checkpoint(FastHeatmap(resolution=84)), pt)
    argv = ["gaze_cost", "--train-steps", "1", "--repeats", "2", "--gaze", str(pt)]
    monkeypatch.setattr(sys, "argv", argv)
    forward = gaze_cost.fusion.WeightedFusion.forward
    gaze_cost.main()
    assert gaze_cost.fusion.WeightedFusion.forward is forward  # patched per model, not the class
    out = capsys.readouterr().out
    rows = re.findall(r"^(.+?)\s+(\d+\.\d+) ms  \((\d+\.\d+), (\d+\.\d+)\)$", out, re.M)
    names = [r[0].strip() for r in rows]
    assert names == [
        "fusion=none",
        "fusion=weighted gaze=learned",
        "weights computed, not applied",
    ]
    assert all(float(ms) > 0 for r in rows for ms in r[1:])
