"""Metrics go to TensorBoard and to metrics.jsonl, under `train/`, `eval/` and `time/` names."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

_NAMESPACES = ("train/", "eval/", "time/", "gaze/", "bench/")


class MetricLogger:
    """Writes one JSON line per logging step and the same scalars to TensorBoard."""

    def __init__(
        self, run_dir: str | Path, tensorboard: bool = True, purge_step: int | None = None
    ):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.path = self.run_dir / "metrics.jsonl"
        self._file = self.path.open("a", encoding="utf-8")
        self._tb = None
        if tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._tb = SummaryWriter(str(self.run_dir / "tb"), purge_step=purge_step)

    def log(self, step: int, metrics: Mapping[str, float]) -> None:
        clean: dict[str, Any] = {}
        for key, value in metrics.items():
            if not key.startswith(_NAMESPACES):
                raise ValueError(f"metric {key!r} must be namespaced as one of {_NAMESPACES}")
            value = float(value)
            clean[key] = value if math.isfinite(value) else None
            if self._tb is not None and math.isfinite(value):
                self._tb.add_scalar(key, value, step)
        self._file.write(json.dumps({"step": int(step), **clean}) + "\n")
        self._file.flush()

    def image(self, tag: str, image_chw: Any, step: int) -> None:
        if self._tb is not None:
            self._tb.add_image(tag, image_chw, step)

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()

    def __enter__(self) -> MetricLogger:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_metrics(path: str | Path) -> list[dict[str, Any]]:
    with Path(path).open(encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]


def copy_metrics_until(src: str | Path, dst: str | Path, last_step: int) -> None:
    """Start a resumed run's metrics.jsonl with the history up to its checkpoint."""
    src, dst = Path(src), Path(dst)
    if not src.exists():
        return
    rows = [r for r in read_metrics(src) if r["step"] <= last_step]
    with dst.open("w", encoding="utf-8") as f:
        for r in rows:
            f.write(json.dumps(r) + "\n")
