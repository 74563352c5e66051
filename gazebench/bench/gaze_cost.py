"""Where weighted fusion's training time goes: a diagnostic for `gazebench bench gaze`.

Times PPO (the bench's `ppo_fps`, same config and frames) four ways, interleaved and repeated:
`fusion=none`; `fusion=weighted gaze=learned`; the same with the weights computed but not
applied (the gaze model and the processor, forward and backward, but no weighting); and with
no processor either (the gaze model in the rollout only). Each figure is a ratio to
`fusion=none`, so it bounds what a faster weighting step could bring the bench's
`gaze_fps_vs_none` to. The last two variants are not models anyone should train.

    python -m gazebench.bench.gaze_cost [--frames 2048] [--repeats 2] [--gaze PT]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

import gazebench  # noqa: F401  (MUJOCO_GL, LP_NUM_THREADS)
import gazebench.models.fusion as fusion
from gazebench.bench.suites import ppo_fps
from gazebench.gaze.models import FastHeatmap, to_checkpoint
from gazebench.gaze.provider import resolve_gaze_checkpoint
from gazebench.runtime.paths import CONF_DIR
from gazebench.runtime.rundir import register_resolvers


def _weights_unused(self, rgb, gaze=None):
    w = self.pooled_weights(gaze.to(rgb.dtype))
    return self.backbone(rgb) + 0.0 * w.mean()  # keeps the processor in the graph


def _no_processor(self, rgb, gaze=None):
    return self.backbone(rgb)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--gaze", default="auto", help="a gaze.pt or train-gaze run (auto: newest)")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="gaze_breakdown_"))
    try:
        gaze_pt = str(resolve_gaze_checkpoint(args.gaze, runs_dir="runs"))
    except Exception:
        gaze_pt = str(tmp / "fast_heatmap.pt")
        torch.save(to_checkpoint(FastHeatmap(resolution=84)), gaze_pt)
    register_resolvers()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        plain = compose("bench", overrides=[f"paths.output_dir={tmp}"])
        weighted = compose(
            "bench",
            overrides=[
                f"paths.output_dir={tmp}",
                "fusion=weighted",
                "gaze=learned",
                f"gaze.checkpoint={gaze_pt}",
            ],
        )
    full = fusion.WeightedFusion.forward
    variants = [
        ("fusion=none", plain, full),
        ("fusion=weighted gaze=learned", weighted, full),
        ("  weights computed, not applied", weighted, _weights_unused),
        ("  gaze model only (no processor)", weighted, _no_processor),
    ]
    rates: dict[str, list[float]] = {name: [] for name, _, _ in variants}
    for _ in range(args.repeats):
        for name, cfg, forward in variants:
            fusion.WeightedFusion.forward = forward
            try:
                rates[name].append(ppo_fps(cfg, args.frames, tmp / "log"))
            finally:
                fusion.WeightedFusion.forward = full
    base = statistics.median(rates["fusion=none"])
    print(f"gaze model: {gaze_pt}")
    for name, r in rates.items():
        fps = statistics.median(r)
        print(f"{name:36s} {fps:7.1f} frames/s   vs none {fps / base:.3f}")


if __name__ == "__main__":
    main()
