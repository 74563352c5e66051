"""How long an ablation's runs take, reckoned from the runs that finished (`gazebench ablate`).

train-ppo has a frame rate that a warm-up measures before the first run (ablate's estimate).
train-gaze and train-tagil have none: their cost is epochs × rows, and with early stopping (the
TAGIL preset: up to 1000 epochs, patience 40) the epochs are known only at the end. What is
known is how long the finished runs of the same cell took, on this machine: an earlier session's
(a resumed ablation reads their summary.json) and this one's as they finish. A run is reckoned at
the mean of its own cell's runs, else of its study's; a study with no finished run yet is not
guessed from another study's (a gaze run and a policy run of the TAGIL preset differ fivefold),
but counted as not yet timed, and the line says so.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

# the machine fields that decide whether a finished run's time says anything about this one's
SAME_MACHINE = ("cpu_model", "cpu_id", "cores", "gpu")

Key = tuple[str, str]  # (study, cell)


def cell_key(study: str, cell: Mapping[str, Any]) -> Key:
    return study, ",".join(f"{k}={'null' if v is None else v}" for k, v in sorted(cell.items()))


def _wall(summary: Mapping[str, Any]) -> float | None:
    # train-tagil's session_wall_s includes its rollouts; a resumed run's wall_s its earlier epochs
    values = [summary.get(k) for k in ("wall_s", "session_wall_s")]
    values = [float(v) for v in values if isinstance(v, (int, float)) and v > 0]
    return max(values) if values else None


def run_seconds(run_dir: Path, machine: Mapping[str, Any]) -> float | None:
    """A finished run's wall time, its eval's included, from its summary.json; None where it has
    none, can't be read, or ran on another machine than `machine` (machine_info's fields)."""
    try:
        summary = json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    theirs = summary.get("machine") if isinstance(summary, dict) else None
    if not isinstance(theirs, dict) or any(theirs.get(k) != machine.get(k) for k in SAME_MACHINE):
        return None
    seconds = _wall(summary)
    if seconds is None:
        return None
    try:
        ev = json.loads((run_dir / "eval" / "summary.json").read_text())
    except (OSError, ValueError):
        return seconds
    return seconds + (_wall(ev) or 0.0) if isinstance(ev, dict) else seconds


class RunTimes:
    """Seconds per finished run of each (study, cell), to reckon the runs left by."""

    def __init__(self) -> None:
        self.seconds: dict[Key, list[float]] = {}

    def add(self, key: Key, seconds: float) -> None:
        self.seconds.setdefault(key, []).append(float(seconds))

    def expected(self, key: Key) -> float | None:
        """The mean of the cell's finished runs, else of its study's, else None."""
        same = self.seconds.get(key)
        if same:
            return float(np.mean(same))
        study = [s for (name, _), times in self.seconds.items() if name == key[0] for s in times]
        return float(np.mean(study)) if study else None

    def remaining(self, keys: Iterable[Key]) -> tuple[float, int, int]:
        """(serial seconds of the runs that can be reckoned, how many those are, how many can't)."""
        total, timed, untimed = 0.0, 0, 0
        for key in keys:
            e = self.expected(key)
            if e is None:
                untimed += 1
            else:
                total += e
                timed += 1
        return total, timed, untimed

    def per_cell(self, keys: Iterable[Key]) -> dict[str, float]:
        """'study cell' -> the seconds each of those runs is reckoned at (for the record)."""
        out = {}
        for key in keys:
            e = self.expected(key)
            if e is not None:
                out[f"{key[0]} {key[1]}".strip()] = round(e, 1)
        return out


def from_runs(finished: Iterable[tuple[Key, Path]], machine: Mapping[str, Any]) -> RunTimes:
    """The RunTimes of runs an earlier session finished: ((study, cell), run dir) pairs."""
    times = RunTimes()
    for key, run_dir in finished:
        seconds = run_seconds(run_dir, machine)
        if seconds is not None:
            times.add(key, seconds)
    return times


__all__ = ["SAME_MACHINE", "RunTimes", "cell_key", "from_runs", "run_seconds"]
