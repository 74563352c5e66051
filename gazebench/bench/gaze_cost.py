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
import time
import types
from collections.abc import Callable
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

import gazebench  # noqa: F401  (MUJOCO_GL, LP_NUM_THREADS)
import gazebench.models.fusion as fusion
from gazebench.bench.suites import minibatch_train_step, ppo_fps
from gazebench.gaze.models import to_checkpoint
from gazebench.gaze.provider import resolve_gaze_checkpoint
from gazebench.runtime.paths import CONF_DIR
from gazebench.runtime.rundir import register_resolvers
from gazebench.tasks.train_gaze import default_image_model


def _weights_unused(self, rgb, gaze=None):
    w = self.pooled_weights(gaze.to(rgb.dtype))
    return self.backbone(rgb) + 0.0 * w.mean()  # keeps the processor in the graph


def _no_processor(self, rgb, gaze=None):
    return self.backbone(rgb)


def _train_step(cfg, forward) -> Callable[[], int]:
    """`suites.minibatch_train_step` of `cfg`'s actor-critic on a random minibatch, with
    `WeightedFusion.forward` replaced by `forward` for this model only."""
    from gazebench.models.factory import make_actor_critic

    torch.manual_seed(0)
    ac = make_actor_critic(cfg, 7)
    for m in ac.modules().modules():
        if isinstance(m, fusion.WeightedFusion):
            m.forward = types.MethodType(forward, m)
    mb, res = int(cfg.algo.minibatch_size), int(cfg.env.resolution)
    inputs = {"pixels": torch.randint(0, 256, (mb, res, res, 3), dtype=torch.uint8)}
    if "gaze" in ac.encoder.in_keys:
        inputs["gaze"] = torch.randint(0, 256, (mb, 1, res, res), dtype=torch.uint8)
    return minibatch_train_step(ac, cfg, inputs)


def _time_steps(step: Callable[[], int], n: int) -> float:
    for _ in range(5):
        step()
    times = []
    for _ in range(n):
        start = time.perf_counter()
        step()
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=2048)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--gaze", default="auto", help="a gaze.pt or train-gaze run (auto: newest)")
    ap.add_argument("--train-steps", type=int, default=0, help="time N train steps a variant")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="gaze_breakdown_"))
    try:
        gaze_pt = str(resolve_gaze_checkpoint(args.gaze, runs_dir="runs"))
    except Exception:
        gaze_pt = str(tmp / "default_gaze_model.pt")
        torch.save(to_checkpoint(default_image_model(84)), gaze_pt)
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
    if args.train_steps > 0:
        torch.set_num_threads(int(plain.train.threads or torch.get_num_threads()))
        steps = {name: _train_step(cfg, fwd) for name, cfg, fwd in variants[:3]}
        ms: dict[str, list[float]] = {name: [] for name in steps}
        for _ in range(args.repeats):
            for name, step in steps.items():
                ms[name].append(_time_steps(step, args.train_steps))
        print(
            f"one train step (minibatch {plain.algo.minibatch_size}), {torch.get_num_threads()} threads:"
        )
        for name, r in ms.items():
            print(
                f"{name:36s} {statistics.median(r):6.2f} ms  ({', '.join(f'{x:.2f}' for x in r)})"
            )
        return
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
