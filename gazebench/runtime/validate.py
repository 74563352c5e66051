"""Small checks that turn a bad config value into a one-line ConfigError naming the field."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gazebench.runtime.errors import ConfigError

_MISSING = object()


def select(cfg: DictConfig, key: str, default: Any = _MISSING) -> Any:
    value = OmegaConf.select(cfg, key, default=default if default is not _MISSING else None)
    if value is None and default is _MISSING:
        raise ConfigError(f"{key} is required but missing")
    return value


def require_choice(cfg: DictConfig, key: str, choices: Iterable[Any]) -> Any:
    choices = list(choices)
    value = select(cfg, key)
    if value not in choices:
        allowed = ", ".join(str(c) for c in choices)
        raise ConfigError(f"{key}={value!r}: must be one of {allowed}")
    return value


def require_int(cfg: DictConfig, key: str, minimum: int | None = None) -> int:
    value = select(cfg, key)
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{key}={value!r}: must be an integer")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{key}={value}: must be an integer >= {minimum}")
    return value


def require_number(
    cfg: DictConfig,
    key: str,
    low: float | None = None,
    high: float | None = None,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
) -> float:
    value = select(cfg, key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{key}={value!r}: must be a number")
    bad_low = low is not None and (value < low or (value == low and not low_inclusive))
    bad_high = high is not None and (value > high or (value == high and not high_inclusive))
    if bad_low or bad_high:
        lo = "-inf" if low is None else f"{low:g}"
        hi = "inf" if high is None else f"{high:g}"
        bracket = ("[" if low_inclusive else "(") + f"{lo}, {hi}" + ("]" if high_inclusive else ")")
        raise ConfigError(f"{key}={value}: must be in {bracket}")
    return float(value)


def require_bool(cfg: DictConfig, key: str) -> bool:
    value = OmegaConf.select(cfg, key)
    if not isinstance(value, bool):
        raise ConfigError(f"{key}={value!r}: must be true or false")
    return value


def value_or_none(cfg: DictConfig, key: str) -> Any:
    """`cfg.<key>`, or None where it is absent or still the mandatory `???`."""
    return OmegaConf.select(cfg, key, default=None, throw_on_missing=False)
