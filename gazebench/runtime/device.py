"""`train.device` (every trainer's): where the networks run (the envs always render on CPU).

`cpu` (the default), `cuda`, `cuda:<index>`, or `auto` (the first CUDA device when there is
one, else the CPU). Asking for CUDA on a machine without it is a one-line config error.
"""

from __future__ import annotations

import re

import torch

from gazebench.runtime.errors import ConfigError

DEVICE_CHOICES = "cpu, cuda, cuda:<index>, auto"


def resolve_device(value: object, field: str) -> torch.device:
    name = "cpu" if value is None else str(value).strip().lower()
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    match = re.fullmatch(r"cuda(?::(\d+))?", name)
    if match is None:
        raise ConfigError(f"{field}={value!r}: must be one of {DEVICE_CHOICES}")
    if not torch.cuda.is_available():
        raise ConfigError(
            f"{field}={value}: this machine has no CUDA device (torch.cuda.is_available() is "
            f"False); use {field}=cpu or {field}=auto"
        )
    index = int(match.group(1) or 0)
    if index >= torch.cuda.device_count():
        raise ConfigError(
            f"{field}={value}: only {torch.cuda.device_count()} CUDA device(s) here "
            f"(cuda:0..cuda:{torch.cuda.device_count() - 1})"
        )
    return torch.device("cuda", index)
