"""The thin Hydra wrapper around each task's `run(cfg) -> dict`, and the pre-flight check.

The pre-flight check composes every job of the command (every cell of a sweep) with the
compose API and validates it *before* Hydra creates a run dir, so bad input exits 2 with one
line and leaves nothing behind, and a sweep never dies on its seventh job.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gazebench.runtime.errors import ConfigError, GazebenchError, TrainingStopped, one_line
from gazebench.runtime.machine import machine_info
from gazebench.runtime.rundir import forget_reservations, register_resolvers, remove_failed_run_dir

RunFn = Callable[[DictConfig], dict]
ValidateFn = Callable[[DictConfig], None] | None
_NOT_GROUPS = {"hydra", "local"}


def group_options(conf_dir: Path, group: str) -> list[str]:
    d = Path(conf_dir) / group
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


@contextmanager
def composer() -> Iterator[Callable[[str, list[str]], DictConfig]]:
    """`compose(config_name, overrides)` on the project's conf/: inside a running Hydra app
    (its config search path), or with its own config dir where none runs (tests, scripts).
    Library code reaches configs this way, never by building a YAML file's path."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from gazebench.runtime.paths import CONF_DIR

    def _compose(name: str, overrides: list[str]) -> DictConfig:
        try:
            return compose(name, overrides=overrides)
        except Exception as e:  # Hydra/OmegaConf composition errors
            raise compose_error(e) from e

    if GlobalHydra.instance().is_initialized():
        yield _compose
    else:
        with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
            yield _compose


def composed_node(
    config_name: str, key: str, overrides: list[str], resolve: bool = False
) -> DictConfig:
    """The node at `key` (e.g. `fusion`) of `config_name` composed with `overrides` (e.g.
    `fusion=weighted`), detached: its interpolations resolve where it is put (or, with
    `resolve`, now, against the config it was composed in)."""
    with composer() as compose:
        cfg = compose(config_name, overrides)
    node = OmegaConf.select(cfg, key)
    if node is None:
        raise ConfigError(f"{config_name} with {' '.join(overrides)} has no {key}")
    return OmegaConf.create(OmegaConf.to_container(node, resolve=resolve))


def _check_group_values(
    conf_dir: Path, overrides: list[str], choices: dict[str, tuple[str, ...]] | None = None
) -> None:
    """Every `group=value` names an option; `choices` narrows a group shared between commands
    to the options this command takes."""
    for ov in overrides:
        if "=" not in ov:
            continue
        key, value = ov.split("=", 1)
        key = key.lstrip("+~")
        group = key.split("@")[0]
        if group in _NOT_GROUPS or not (Path(conf_dir) / group).is_dir():
            continue
        options = list((choices or {}).get(group) or group_options(conf_dir, group))
        for v in value.split(","):
            v = v.strip()
            if v and v != "null" and v not in options:
                raise ConfigError(
                    f"{group}={v!r} is not available; choose one of: {', '.join(options)}"
                )


def _jobs(overrides: list[str], multirun: bool) -> list[list[str]]:
    if not multirun:
        return [overrides]
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.errors import OverrideParseException

    parser = OverridesParser.create()
    try:
        parsed = parser.parse_overrides(overrides)
    except OverrideParseException as e:  # say which argument, and what a sweep looks like
        for o in overrides:
            try:
                parser.parse_overrides([o])
            except OverrideParseException as bad:
                reason = one_line(str(bad)).split(" See https://")[0]
                reason = reason.removeprefix(f"Error parsing override '{o}' ")
                raise ConfigError(
                    f"{o!r}: not an override a sweep can read ({reason}); write key=value, "
                    "key=a,b,c or key=range(start,stop)"
                ) from e
        raise
    return [list(job) for batch in BasicSweeper.split_arguments(parsed, None) for job in batch]


def compose_error(e: Exception) -> ConfigError:
    """A Hydra/OmegaConf composition error as one line."""
    return ConfigError(one_line(str(e)))


def _preset_error(e: Exception, job: list[str], config_name: str) -> ConfigError | None:
    """Hydra's "In 'experiment/x': Could not override 'reward'" for an experiment preset of
    another command, said as what it is."""
    import re

    m = re.search(r"In '(\w+)/([\w.-]+)': Could not override '([\w.]+)'", str(e))
    if not m or f"{m.group(1)}={m.group(2)}" not in job:
        return None
    group, name, missing = m.groups()
    return ConfigError(
        f"{group}={name} is a preset of another command: it sets the '{missing}' group, which "
        f"this command ({config_name.replace('_', '-')}) does not have"
    )


def _config_keys(cfg: Any, prefix: str = "") -> Iterator[str]:
    if isinstance(cfg, DictConfig):
        for k in cfg.keys():
            key = f"{prefix}{k}"
            yield key
            yield from _config_keys(cfg._get_node(k), f"{key}.")


def _unknown_key_error(
    e: Exception, job: list[str], config_name: str, compose
) -> ConfigError | None:
    """Hydra's "Could not override 'trian.seed'. To append to your config use +trian.seed=1"
    for a key the config does not have, said as that, with the nearest keys it does have."""
    import re

    m = re.search(r"Could not override '([\w.\-]+)'\.\s*To append to your config use \+", str(e))
    if not m:
        return None
    key = m.group(1)
    rest = [o for o in job if o.split("=", 1)[0].lstrip("+~") != key]
    try:
        base = compose(config_name, overrides=rest)
    except Exception:  # another bad override: Hydra's own message names the first one
        return None
    absent = object()
    if OmegaConf.select(base, key, default=absent) is not absent:
        return None  # the key exists; its value is what Hydra refused
    return ConfigError(
        f"{key}: no such key in the {config_name.replace('_', '-')} config{_near_keys(key, base)}"
    )


def _near_keys(key: str, base: DictConfig) -> str:
    """ "; did you mean a or b?" with the config's keys nearest `key` (never `key` itself, which
    a dotted dict key, e.g. a grid's, can be), or "" where none is near."""
    import difflib

    keys = [k for k in _config_keys(base) if k != key]
    near = difflib.get_close_matches(key, keys, n=3, cutoff=0.75)
    return f"; did you mean {' or '.join(near)}?" if near else ""


def _appended_key_error(job: list[str], config_name: str, compose) -> ConfigError | None:
    """`+trian.seed=1`: Hydra appends the key and the run goes on without it, as no part of
    the command reads a section it does not have. A dotted `+` key whose first part is not a
    section of the config is said as a key the config lacks, with the nearest it has. (A `+`
    key inside a section, e.g. eval's open `env:`, and `+group=option` stay as Hydra has them.)"""

    for o in job:
        if not o.startswith("+") or o.startswith("++") or "=" not in o:
            continue
        key = o[1:].split("=", 1)[0]
        if "." not in key or "/" in key or key.startswith("hydra"):
            continue
        base = compose(config_name, overrides=[x for x in job if x is not o])
        if key.split(".", 1)[0] in base:
            continue
        return ConfigError(
            f"+{key}: no such section in the {config_name.replace('_', '-')} config "
            f"(+ appends a key that nothing here reads){_near_keys(key, base)}"
        )
    return None


# Keys several commands share, each checked the same way before a command's own validate.
SEED_LIMIT = 2**32  # numpy's and gymnasium's seeds: non-negative, below 2**32
THREAD_KEYS = ("train.threads", "threads")  # torch's intra-op threads; null: all cores


def check_common(cfg: DictConfig) -> None:
    """`seed` an integer in [0, 2**32); every thread count null (all cores) or an integer >= 1.
    Otherwise numpy, gymnasium or torch refuse them mid-run, as a traceback."""
    seed = OmegaConf.select(cfg, "seed", default=None)
    if "seed" in cfg and (
        isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < SEED_LIMIT
    ):
        raise ConfigError(f"seed={seed!r}: must be an integer in [0, 2**32)")
    for key in THREAD_KEYS:
        value = OmegaConf.select(cfg, key, default=None)
        if value is not None and (
            isinstance(value, bool) or not isinstance(value, int) or value < 1
        ):
            raise ConfigError(f"{key}={value!r}: must be null (all cores) or an integer >= 1")


def precheck(
    conf_dir: Path,
    config_name: str,
    overrides: list[str],
    multirun: bool,
    validate: ValidateFn,
    group_choices: dict[str, tuple[str, ...]] | None = None,
) -> None:
    """Compose and validate every job; raise ConfigError with one line on the first bad one.

    `group_choices` (a task module's GROUP_CHOICES) lists the options of a shared group that
    this command takes, e.g. eval's `policy`."""
    from hydra import compose, initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    register_resolvers()
    _check_group_values(conf_dir, overrides, group_choices)
    overrides = [o for o in overrides if not o.lstrip("+~").startswith("hydra")]
    try:
        jobs = _jobs(overrides, multirun)
    except (HydraException, OmegaConfBaseException, ValueError) as e:
        raise compose_error(e) from e
    with initialize_config_dir(str(conf_dir), version_base="1.3"):
        for job in jobs:
            try:
                cfg = compose(config_name, overrides=job)
            except (HydraException, OmegaConfBaseException) as e:
                raise (
                    _preset_error(e, job, config_name)
                    or _unknown_key_error(e, job, config_name, compose)
                    or compose_error(e)
                ) from e
            appended = _appended_key_error(job, config_name, compose)
            if appended is not None:
                raise appended
            check_common(cfg)
            if validate is not None:
                validate(cfg)


def execute(cfg: DictConfig, run: RunFn, validate: ValidateFn = None) -> dict:
    """Run a task; on bad input remove its run dir, print one line and exit 2."""
    run_dir = str(cfg.paths.output_dir)
    try:
        check_common(cfg)
        if validate is not None:
            validate(cfg)
        write_run_config(cfg)
        metrics = run(cfg)
    except GazebenchError as e:
        remove_failed_run_dir(run_dir)
        print(f"gazebench: error: {one_line(str(e))}", file=sys.stderr)
        raise SystemExit(e.exit_code) from None
    except TrainingStopped as e:
        from gazebench.runtime.checkpoint import newest_checkpoint  # torch: only when needed

        last = newest_checkpoint(run_dir)
        kept = f"its last good checkpoint: {last}" if last else "no checkpoint was written yet"
        print(f"gazebench: stopped: {one_line(str(e))}", file=sys.stderr)
        print(f"run_dir={run_dir} is kept, {kept}", file=sys.stderr)
        raise SystemExit(e.exit_code) from None
    except KeyboardInterrupt:
        print(f"interrupted; run_dir={run_dir}", file=sys.stderr)
        raise SystemExit(130) from None
    print(f"run_dir={run_dir}", flush=True)
    return metrics


RUN_CONFIG = "config.yaml"


def write_run_config(cfg: DictConfig) -> Path:
    """`<run dir>/config.yaml`: the config as the run uses it, after validation has resolved
    what the composed one leaves open (`gaze.source=auto`, `gaze.checkpoint=auto` become the
    source and the gaze.pt path). `.hydra/config.yaml` keeps the config as composed."""
    path = Path(cfg.paths.output_dir) / RUN_CONFIG
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write(OmegaConf.to_yaml(cfg))
    os.replace(tmp, path)
    return path


def hydra_main(conf_dir: Path, config_name: str, run: RunFn, validate: ValidateFn = None) -> int:
    import hydra

    register_resolvers()
    forget_reservations()  # two commands in one process (tests) never share a run dir

    @hydra.main(config_path=str(conf_dir), config_name=config_name, version_base="1.3")
    def _entry(cfg: DictConfig) -> None:
        execute(cfg, run, validate)

    _entry()
    return 0


def write_json_atomic(path: str | Path, payload: Any) -> Path:
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        json.dump(payload, f, indent=2, sort_keys=True, default=_json_default)
        f.write("\n")
    os.replace(tmp, path)
    return path


def _json_default(o: Any) -> Any:
    if hasattr(o, "item"):
        return o.item()
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def write_summary(cfg: DictConfig, metrics: dict, **extra: Any) -> Path:
    """summary.json: the final metrics plus what is needed to reproduce the run: the command,
    its arguments, the seed, the machine and the git commit of the code (`-dirty` when the
    checkout had uncommitted changes; null for an installed wheel)."""
    from gazebench.runtime.provenance import git_commit

    payload = {
        "command": OmegaConf.select(cfg, "task_name"),
        "argv": sys.argv,
        "seed": OmegaConf.select(cfg, "seed"),
        "git_commit": git_commit(),
        "metrics": metrics,
        "machine": machine_info(),
        **extra,
    }
    return write_json_atomic(Path(cfg.paths.output_dir) / "summary.json", payload)
