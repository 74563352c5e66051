"""Loading a backbone's weights: `backbone.weights` is null (random init), `imagenet` (the
architecture's default torchvision weights, from torch's hub cache or a download), a
torchvision weight name (e.g. `IMAGENET1K_V1`), or a local state-dict file.

Loading is strict on the modules a backbone keeps: a file for another architecture is refused
in one line naming its first missing and unexpected keys. It never falls back to random
weights silently; the run log says which weights were loaded.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from pathlib import Path
from urllib.parse import urlparse

import torch
import torch.nn as nn

from gazebench.runtime.errors import ConfigError

log = logging.getLogger(__name__)
IMAGENET = "imagenet"
RANDOM = (None, "", "none", "null", "random")
StateRemap = Callable[[dict[str, torch.Tensor]], dict[str, torch.Tensor]]


def load_weights(
    net: nn.Module,
    weights: str | None,
    arch: str,
    field: str = "backbone.weights",
    torchvision_arch: str | None = None,
    remap: StateRemap | None = None,
    ignore: Iterable[str] = (),
) -> str:
    """Load `weights` into `net` and return where they came from ("random init" for null).

    `torchvision_arch` names the torchvision builder whose weight enum `imagenet` and weight
    names refer to (None: this backbone has none, only files). `remap` turns a file's keys into
    `net`'s (e.g. DINO's layout into torchvision's); keys starting with one of `ignore` (a
    classifier the backbone drops) are left out on both sides.
    """
    if weights in RANDOM:
        log.info("%s: random init (no weights given)", arch)
        return "random init"
    path = _weights_file(weights, arch, torchvision_arch, field)
    if path is not None:
        state = _read_state(path, field)
        source = str(path)
    else:
        state = _torchvision_state(torchvision_arch, str(weights), field)
        source = f"torchvision {torchvision_arch} {weights}"
    if remap is not None:
        state = remap(state)
    _load_strict(net, state, field, str(weights), arch, tuple(ignore))
    log.info("%s: weights from %s", arch, source)
    return source


def check_weights(
    weights: str | None, arch: str, torchvision_arch: str | None, field: str = "backbone.weights"
) -> None:
    """At config time, before any run starts: a file must exist, and torchvision weights must
    be in torch's cache or downloadable now (the download lands in the cache the run reads).
    A grid of runs thus stops before its first cell, not in each one."""
    if weights in RANDOM or _weights_file(weights, arch, torchvision_arch, field) is not None:
        return
    spec = torchvision_weight(torchvision_arch, str(weights), field)
    cached = cached_weight_file(spec.url)
    if cached.is_file():
        return
    try:
        cached.parent.mkdir(parents=True, exist_ok=True)
        torch.hub.download_url_to_file(spec.url, str(cached), progress=False)
    except Exception as e:  # offline: URLError/OSError
        raise _not_cached(torchvision_arch, str(weights), spec.url, field, e) from e


def _weights_file(weights: str, arch: str, torchvision_arch: str | None, field: str) -> Path | None:
    """The state-dict file `weights` names (it must exist), or None for a torchvision weight
    name, which only a backbone with torchvision weights takes."""
    path = Path(str(weights)).expanduser()
    if path.exists() or path.suffix in (".pt", ".pth", ".tar", ".bin"):
        if not path.is_file():
            raise ConfigError(f"{field}={weights}: no such file")
        return path
    if torchvision_arch is None:
        raise ConfigError(
            f"{field}={weights!r}: {arch} has no torchvision weights; pass a local "
            "state-dict file (backbone.weights=<file>)"
        )
    return None


def _not_cached(arch: str, name: str, url: str, field: str, e: Exception) -> ConfigError:
    return ConfigError(
        f"{field}={name}: {arch}'s weights are not in torch's cache ({cached_weight_file(url)}) "
        f"and could not be downloaded ({type(e).__name__}); download {url} to that path, or "
        f"pass {field}=<state-dict file>"
    )


def _read_state(path: Path, field: str) -> dict[str, torch.Tensor]:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several types for a bad file
        raise ConfigError(f"{field}={path}: not a readable state dict ({type(e).__name__})") from e
    if isinstance(state, dict):
        for key in ("state_dict", "model", "teacher"):  # training checkpoints nest the weights
            if key in state and isinstance(state[key], dict):
                state = state[key]
                break
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ConfigError(f"{field}={path}: not a state dict (a mapping of names to tensors)")
    return state


def torchvision_weight(arch: str, name: str, field: str = "backbone.weights"):
    """torchvision's weight enum member for `name` (`imagenet` = the arch's DEFAULT)."""
    import torchvision

    try:
        enum = torchvision.models.get_model_weights(arch)
        return enum.DEFAULT if name == IMAGENET else enum[name]
    except (KeyError, ValueError, AttributeError) as e:
        raise ConfigError(
            f"{field}={name!r}: not a local file, `imagenet` nor a torchvision weight of {arch}"
        ) from e


def cached_weight_file(url: str) -> Path:
    """Where torch's hub cache keeps the file of `url` ($TORCH_HOME/hub/checkpoints)."""
    return Path(torch.hub.get_dir()) / "checkpoints" / Path(urlparse(url).path).name


def _torchvision_state(arch: str, name: str, field: str) -> dict[str, torch.Tensor]:
    spec = torchvision_weight(arch, name, field)
    try:
        return torch.hub.load_state_dict_from_url(
            spec.url, map_location="cpu", progress=False, check_hash=False, weights_only=True
        )
    except Exception as e:  # offline: URLError/OSError from the download
        raise _not_cached(arch, name, spec.url, field, e) from e


def _load_strict(
    net: nn.Module, state: dict, field: str, weights: str, arch: str, ignore: tuple[str, ...]
) -> None:
    def kept(keys: Iterable[str]) -> set[str]:
        return {k for k in keys if not k.startswith(ignore)} if ignore else set(keys)

    want = kept(net.state_dict())
    have = kept(state)
    missing, unexpected = sorted(want - have), sorted(have - want)
    if missing or unexpected:
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing[:3])}" + (" ..." if len(missing) > 3 else ""))
        if unexpected:
            parts.append(
                f"unexpected {', '.join(unexpected[:3])}" + (" ..." if len(unexpected) > 3 else "")
            )
        raise ConfigError(
            f"{field}={weights}: not a {arch} state dict ({len(missing)} keys missing, "
            f"{len(unexpected)} unexpected: {'; '.join(parts)})"
        )
    try:
        net.load_state_dict({k: state[k] for k in have}, strict=False)
    except RuntimeError as e:  # same names, other shapes
        detail = " ".join(str(e).split())[:200]
        raise ConfigError(f"{field}={weights}: does not fit a {arch}: {detail}") from e
