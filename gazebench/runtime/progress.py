"""A rich progress bar for training: frames, fps, ETA and the latest success rate."""

from __future__ import annotations

import sys
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn


class TrainProgress:
    def __init__(self, total_frames: int, enabled: bool = True, start: int = 0):
        self.enabled = enabled and sys.stderr.isatty()
        self.total, self.start = total_frames, start
        self._progress: Progress | None = None
        self._task: Any = None

    def __enter__(self) -> TrainProgress:
        if self.enabled:
            self._progress = Progress(
                TextColumn("[bold]frames"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[fps]:>6.0f} fps"),
                TextColumn("success {task.fields[success]}"),
                TimeRemainingColumn(),
                transient=False,
            )
            self._progress.__enter__()
            self._task = self._progress.add_task(
                "train", total=self.total, completed=self.start, fps=0.0, success="-"
            )
        return self

    def update(self, state: Any, metrics: dict[str, float]) -> None:
        if self._progress is None:
            return
        success = metrics.get("train/success_rate")
        self._progress.update(
            self._task,
            completed=min(state.frames, self.total),
            fps=metrics.get("time/fps", 0.0),
            success="-" if success is None else f"{success:.2f}",
        )

    def __exit__(self, *exc: object) -> None:
        if self._progress is not None:
            self._progress.__exit__(*exc)
