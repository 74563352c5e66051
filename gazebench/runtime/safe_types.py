"""The classes a gazebench checkpoint may hold besides tensors and plain data.

Checkpoints are read with `torch.load(weights_only=True)` (runtime/checkpoint.py), which
unpickles only tensors, containers and numbers unless a class is allowlisted. A trainer's state
class (PPO's counters, BC's early-stopping record, an env's episode tracker) is allowlisted by
decorating it with `@checkpoint_type` where it is defined; nothing else a file names is ever
imported or built, so a checkpoint from elsewhere cannot run code on load.
"""

from __future__ import annotations

from typing import TypeVar

T = TypeVar("T", bound=type)

CHECKPOINT_TYPES: list[type] = []


def checkpoint_type(cls: T) -> T:
    """Class decorator: instances of `cls` may be saved in, and loaded from, a checkpoint.

    The class must pickle as plain state (a dataclass of numbers, strings, lists, dicts, sets,
    tuples, arrays and tensors); give it `__getstate__`/`__setstate__` for anything else.
    """
    if cls not in CHECKPOINT_TYPES:
        CHECKPOINT_TYPES.append(cls)
    return cls


__all__ = ["CHECKPOINT_TYPES", "checkpoint_type"]
