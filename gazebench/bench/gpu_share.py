"""Is a GPU run bound by the envs or by the GPU? Trains a train-ppo config on CUDA for a few
thousand frames under torch.profiler and prints its frames/s and the GPU's busy share: the
union of the CUDA kernel and copy intervals over the timed wall time. A share far below 1 says
the GPU waits for the CPU (rendering, the collector); near 1, the GPU is the bottleneck.

    python -m gazebench.bench.gpu_share [--frames 4096] [train-ppo overrides...]

`make device-check` runs it for the seed's full-size setting (224 x 224, ResNet18) with env
workers on every core, lock-step and double-buffered, and with `backbone.frozen=true`. The
profiler's own overhead slows the CPU side a little, so the share is if anything low. Exits 2
with one line where there is no CUDA device.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import torch


def busy_us(intervals: Iterable[tuple[float, float]]) -> float:
    """Length of the union of (start, end) intervals: kernels on several streams overlap."""
    total, end = 0.0, float("-inf")
    for lo, hi in sorted(intervals):
        if hi <= end:
            continue
        total += hi - max(lo, end)
        end = hi
    return total


def device_intervals(events: Iterable[Any]) -> list[tuple[float, float]]:
    """(start, end) in µs of the profiler's device-side events (kernels, memcpy, memset)."""
    from torch.autograd import DeviceType

    out = []
    for e in events:
        if getattr(e, "device_type", None) == DeviceType.CUDA:
            out.append((float(e.time_range.start), float(e.time_range.end)))
    return out


def measure(overrides: list[str], frames: int) -> dict[str, float]:
    from torch.profiler import ProfilerActivity, profile

    from gazebench.bench.suites import train_once
    from gazebench.runtime.errors import ConfigError
    from gazebench.runtime.hydra_entry import composer

    if not torch.cuda.is_available():
        raise ConfigError(
            "gpu_share: this machine has no CUDA device (torch.cuda.is_available() is False)"
        )
    with composer() as compose:
        cfg = compose("train_ppo", [*overrides, "train.device=cuda", "train.progress=false"])
    device = torch.device("cuda", torch.cuda.current_device())
    prof: dict[str, Any] = {}

    def around():
        prof["p"] = profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA])
        return prof["p"]

    with tempfile.TemporaryDirectory() as tmp:
        per_update = int(cfg.env.num_envs) * int(cfg.algo.rollout_steps)
        train_once(cfg, per_update, Path(tmp) / "warmup", device=device)  # cuDNN autotuning
        fps = train_once(cfg, max(frames, per_update), Path(tmp) / "timed", device, around)
    events = prof["p"].events()
    intervals = device_intervals(events)
    span = max(e.time_range.end for e in events) - min(e.time_range.start for e in events)
    return {"fps": fps, "gpu_busy_share": busy_us(intervals) / span if span > 0 else 0.0}


def main(argv: list[str] | None = None) -> int:
    from gazebench.runtime.errors import ConfigError
    from gazebench.runtime.machine import machine_line

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=4096)
    ap.add_argument("overrides", nargs="*")
    args = ap.parse_args(argv)
    try:
        out = measure(args.overrides, args.frames)
    except ConfigError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"machine: {machine_line()}")
    print(
        f"gpu_share: {' '.join(args.overrides) or '(defaults)'}: {out['fps']:.1f} frames/s, "
        f"GPU busy {out['gpu_busy_share']:.3f} of the wall time"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
