"""`gazebench ablate ablation=<preset>`: a named grid of train runs with seeds, then tables.

A preset (conf/ablation/*.yaml) names the command, base overrides, the factors and their
values, the number of seeds, the metrics and the pairwise comparisons (`compare:`). Each run
(cell × seed) goes to `<run dir>/<k>/` with its full config in `.hydra/`, like a Hydra
multirun job, and `ablate_job.json` saying which cell and seed it is. `ablate.jobs=N` runs N
of them at a time in spawned processes, the cores split between them.

Before the first run, a short warm-up of the first train-ppo run's config measures frames/s,
runs of other commands are reckoned from the finished runs of their cell or study on this
machine (`run_times`: a resumed ablation's), and the estimated wall time is printed; after each
run, the time left; the actual one is printed at the end. Both go to
summary.json. `resume=<ablate run dir>` reruns only the runs without summary.json there.

The tables (`ablation.md`, `ablation.csv`) give per cell mean ± std over seeds, a 95%
stratified bootstrap CI and the IQM over seeds × eval episodes (rliable, Agarwal et al. 2021),
and for each comparison Welch's t-test, a bootstrap CI of the difference and Holm-adjusted
p-values. `ablation.png` has bars with CIs; `ablation_curve_<metric>.png` learning curves.
"""

from __future__ import annotations

import copy
import csv
import ctypes
import importlib
import itertools
import json
import logging
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from gazebench.runtime.errors import ConfigError, one_line
from gazebench.runtime.hydra_entry import composer, write_json_atomic, write_summary
from gazebench.runtime.validate import require_int, require_number
from gazebench.tasks.launchers import make_executor, run_on_executor, validate_launcher
from gazebench.tasks.registry import RENAMED_OPTIONS, TASKS, renamed_override
from gazebench.tasks.run_times import Key, RunTimes, cell_key, from_runs

log = logging.getLogger(__name__)
KINDS = ("grid", "ofat")
# command -> (config name, task module), for the commands a preset may ablate; from the CLI's table
COMMANDS = {
    name: (TASKS[name].config_name, TASKS[name].module)
    for name in ("train-ppo", "train-gaze", "train-tagil")
}
# Each command's torch intra-op thread setting (null = all cores); eval's too.
THREAD_KEYS = {
    "train-ppo": "train.threads",
    "train-gaze": "train.threads",
    "train-tagil": "train.threads",
    "eval": "threads",
}
# eval.json's per-episode field behind each eval/... mean (algos/evaluation.py EvalResult.summary).
EPISODE_FIELDS = {
    "eval/success_rate": "success",
    "eval/spl": "spl",
    "eval/soft_spl": "soft_spl",
    "eval/episode_length": "length",
    "eval/episode_reward": "return",
    "eval/coverage": "coverage",
    "eval/collisions_per_episode": "collisions",
    "eval/gaze_iou": "gaze_iou",
    "eval/blindness": "blindness",
}
# Keys of the ablate config itself; the CLI passes every other override to the cells.
OWN_KEYS = (
    "ablation",
    "ablate",
    "resume",
    "seed",
    "name",
    "overrides",
    "hydra",
    "paths",
    "debug",
    "task_name",
)
JOB_FILE = "ablate_job.json"  # in each run's dir: its study, cell, seed and number
START_FILE = "ablate.json"  # in the ablate dir: command, commit, machine, estimate, sessions
UNFINISHED_DIR = ".unfinished"  # where a resume moves the dirs of runs that did not finish
_TEST_KEYS = ("factor", "a", "b", "metric", "t", "p", "p_holm", "diff", "diff_lo", "diff_hi")
# a compare: entry with these tests an interaction (a difference across another factor)
_INTERACTION_KEYS = ("by", "by_a", "by_b")
# a preset's keys that change no run: dirs that differ only in them pool (`check_pool`)
_ANALYSIS_KEYS = ("compare", "ttest", "metrics", "paper")
_COUNT_KEYS = ("n_a", "n_b", "n_a_by_b", "n_b_by_b")
# seeds a group that would give the test 80% power, were the observed difference the true one
_POWER_KEY = "seeds_for_80pct_power"


# -- the grid ------------------------------------------------------------------------------------
def cells(ablation: DictConfig) -> list[dict[str, Any]]:
    """The factor settings of each cell (without seeds), in a stable order."""
    grid = {str(k): list(v) for k, v in ablation.grid.items()}
    if ablation.kind == "grid":
        return [
            dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())
        ]
    base = {k: v[0] for k, v in grid.items()}
    out = [dict(base)]
    for key, values in grid.items():
        for v in values[1:]:
            out.append({**base, key: v})
    return out


def _fmt(value: Any) -> str:
    return "null" if value is None else str(value)


def cell_overrides(
    ablation: DictConfig, extra: list[str], cell: dict[str, Any], seed: int
) -> list[str]:
    given = [*ablation.base, *extra, *(f"{k}={_fmt(v)}" for k, v in cell.items())]
    # old key spellings (gaze_train.threads, bc.threads, ...) in a preset or override still run
    command = str(ablation.command)
    return [*(renamed_override(str(o), command)[0] for o in given), f"seed={seed}"]


def _studies(ab: DictConfig) -> list[tuple[str, DictConfig]]:
    """The preset's extra studies (run first, e.g. TAGIL's Table 1), then its main grid."""
    out = []
    for name, study in (ab.get("studies") or {}).items():
        merged = OmegaConf.merge(
            {"kind": "grid", "seeds": ab.seeds, "eval_episodes": 0, "base": []}, study
        )
        out.append((str(name), merged))
    return [*out, ("main", ab)]


def _evaluates(study: DictConfig) -> bool:
    """PPO cells with eval_episodes > 0 get a held-out eval; other metrics come from training."""
    return int(study.eval_episodes) > 0 and study.command == "train-ppo"


def _split(study: DictConfig) -> str:
    return "eval" if int(study.eval_episodes) > 0 or study.command != "train-ppo" else "train"


@dataclass
class Job:
    index: int
    study: str
    cell: dict[str, Any]
    seed: int
    overrides: list[str]
    dir: Path
    evaluate: bool = False


def _jobs(name: str, study: DictConfig, cfg: DictConfig, start: int, run_dir: Path) -> list[Job]:
    """The study's runs, numbered from `start` (cells in order, seeds within a cell)."""
    out = []
    for cell in cells(study):
        for s in range(int(study.seeds)):
            seed = int(cfg.seed) + s
            k = start + len(out)
            out.append(
                Job(
                    k,
                    name,
                    cell,
                    seed,
                    cell_overrides(study, list(cfg.overrides), cell, seed),
                    run_dir / str(k),
                    _evaluates(study),
                )
            )
    return out


ORDERS = ("cells", "seeds")


def run_order(jobs: list[Job], order: str) -> list[Job]:
    """The order a study's runs start in (`ablate.order`). Their numbers (and so their dirs and
    a resumption) do not change with it. cells: cell by cell, every seed of a cell before the
    next cell's; seeds: seed by seed, every cell of a seed before the next seed's, so that an
    ablation stopped part-way holds whole seeds of every cell, which its tables can compare."""
    if order == "cells":
        return list(jobs)
    return sorted(jobs, key=lambda j: (j.seed, j.index))


def _selected(cfg: DictConfig) -> list[str] | None:
    """`ablate.studies`: the names of the studies to run, or None for all."""
    value = OmegaConf.select(cfg, "ablate.studies")
    return None if value is None else [str(v) for v in value]


def _all_jobs(cfg: DictConfig, run_dir: Path) -> list[tuple[str, DictConfig, list[Job]]]:
    """Each study to run (`ablate.studies`) with its runs, numbered as in the whole preset."""
    out, start = [], 0
    selected = _selected(cfg)
    for name, study in _studies(cfg.ablation):
        jobs = _jobs(name, study, cfg, start, run_dir)
        if selected is None or name in selected:
            out.append((name, study, jobs))
        start += len(jobs)
    return out


def _validate_selected(cfg: DictConfig) -> list[str] | None:
    """`ablate.studies` checked: the studies to run (`_selected`)."""
    value = OmegaConf.select(cfg, "ablate.studies")
    names = [name for name, _ in _studies(cfg.ablation)]
    allowed = f"null (all) or a list of {', '.join(names)}"
    if value is None:
        return None
    if not OmegaConf.is_list(value) or len(value) == 0:
        raise ConfigError(f"ablate.studies={value!r}: must be {allowed}")
    selected = _selected(cfg)
    for v, name in zip(value, selected, strict=True):
        if name not in names:
            raise ConfigError(
                f"ablate.studies: {v!r} is not a study of this preset; must be {allowed}"
            )
    for name, study in _studies(cfg.ablation):
        src = study.get("checkpoint_from")
        if name in selected and src is not None and str(src.study) not in selected:
            raise ConfigError(
                f"ablate.studies={selected}: study {name} reads the checkpoints of study {src.study}; "
                f"list {src.study} too (its finished runs are not rerun)"
            )
    return selected


def _finished(job_dir: Path, evaluates: bool) -> bool:
    train_done = (job_dir / "summary.json").is_file()
    return train_done and (not evaluates or (job_dir / "eval" / "summary.json").is_file())


# -- validation ----------------------------------------------------------------------------------
def _spec_values(spec: dict[str, Any]) -> list[tuple[str, Any, str]]:
    """(factor, value, key) of each cell setting a comparison reads: a and b, and, for an
    interaction, its `by` levels."""
    out = [(spec["factor"], spec["a"], "a"), (spec["factor"], spec["b"], "b")]
    if "by" in spec:
        out += [(spec["by"], spec["by_a"], "by_a"), (spec["by"], spec["by_b"], "by_b")]
    return out


def _held(grid: Any, factor: str) -> list[str]:
    return [_fmt(v) for v in (grid.get(factor) if grid is not None else None) or []]


def _compare_specs(study: DictConfig, runnable: bool = True) -> list[dict[str, Any]]:
    """The preset's `compare:` list, plus the older single `ttest:`; metric defaults to the
    first. `runnable`: only those whose values the study's grid runs (a grid narrowed by an
    override leaves some out: `validate_compare` says which)."""
    specs = list(study.get("compare") or [])
    if study.get("ttest"):
        specs.append(study.ttest)
    first = next(iter(study.metrics))
    out = [
        {
            "factor": str(s.get("factor")),
            "a": s.get("a"),
            "b": s.get("b"),
            "metric": str(s.get("metric") or first),
            **({k: (str(s[k]) if k == "by" else s[k]) for k in _INTERACTION_KEYS if k in s}),
        }
        for s in specs
    ]
    grid = study.get("grid")
    if not runnable or grid is None:
        return out
    return [s for s in out if all(_fmt(v) in _held(grid, f) for f, v, _ in _spec_values(s))]


def _validate_interaction(name: str, ab: DictConfig, spec: dict[str, Any]) -> None:
    """An interaction entry: {factor, a, b, by, by_a, by_b}, `by` another factor of a grid."""
    given = [k for k in _INTERACTION_KEYS if k in spec]
    if not given:
        return
    if len(given) < len(_INTERACTION_KEYS):
        raise ConfigError(
            f"{name}: an interaction needs by, by_a and by_b together (got "
            f"{', '.join(given)}), e.g. {{factor: fusion, a: weighted, b: none, "
            "by: env.complexity, by_a: complex, by_b: simple}"
        )
    if ab.kind != "grid":
        raise ConfigError(
            f"{name}: an interaction (by: {spec['by']}) needs kind: grid, where every "
            f"combination runs (kind: {ab.kind})"
        )
    if not _held(ab.grid, spec["by"]) or spec["by"] == spec["factor"]:
        others = [str(f) for f in ab.grid if str(f) != spec["factor"]]
        raise ConfigError(
            f"{name}: by={spec['by']!r} must be another factor of the grid: one of "
            f"{', '.join(others) or '(none: the grid has one factor)'}"
        )
    if _fmt(spec["by_a"]) == _fmt(spec["by_b"]):
        raise ConfigError(f"{name}: by_a and by_b must differ (both {_fmt(spec['by_a'])})")


def _describe(spec: dict[str, Any]) -> str:
    text = f"{spec['factor']}={_fmt(spec['a'])} vs {_fmt(spec['b'])}"
    return text + (f" by {spec['by']}" if "by" in spec else "")


def validate_compare(name: str, ab: DictConfig, preset_grid: Any = None) -> None:
    """A study's `compare:` (and old `ttest:`) entries, `name` in messages (ablation.compare):
    factors, values and metrics the study has. A value the grid lacks is an error, unless the
    preset's own grid (`preset_grid`) has it: a grid narrowed by an override (e.g. one
    complexity) cannot run that comparison, which is then left out with a warning."""
    compare = ab.get("compare")
    if compare is not None and not OmegaConf.is_list(compare):
        raise ConfigError(f"{name}: must be a list of {{factor, a, b[, metric]}}")
    for spec in _compare_specs(ab, runnable=False):
        if not _held(ab.grid, spec["factor"]):
            raise ConfigError(
                f"{name}: factor {spec['factor']!r} is not in the grid; choose one of {', '.join(map(str, ab.grid))}"
            )
        _validate_interaction(name, ab, spec)
        if spec["metric"] not in ab.metrics:
            raise ConfigError(
                f"{name}: metric {spec['metric']!r} is not one of {', '.join(map(str, ab.metrics))}"
            )
        for factor, value, side in _spec_values(spec):
            values = _held(ab.grid, factor)
            if _fmt(value) in values:
                continue
            if _fmt(value) in _held(preset_grid, factor):
                log.warning(
                    "%s: %s needs %s=%s, which this grid (%s: %s) does not run; left out",
                    name,
                    _describe(spec),
                    factor,
                    _fmt(value),
                    factor,
                    ", ".join(values),
                )
                break
            raise ConfigError(
                f"{name}: {factor}={_fmt(value)} ({side}) is not one of its values {', '.join(values)}"
            )


def _preset_grid(ab: DictConfig, study: str) -> DictConfig | None:
    """The grid of study `study` as the preset file conf/ablation/<name>.yaml writes it (None
    where there is no such file): what an override may have narrowed."""
    from gazebench.runtime.paths import CONF_DIR

    path = CONF_DIR / "ablation" / f"{_preset_name(ab.get('name'))}.yaml"
    if not path.is_file():
        return None
    preset = OmegaConf.load(path)
    node = preset if study == "main" else OmegaConf.select(preset, f"studies.{study}")
    return node.get("grid") if node is not None else None


def _validate_study(name: str, ab: DictConfig, cfg: DictConfig, compose) -> None:
    field_ = "ablation" if name == "main" else f"ablation.studies.{name}"
    if ab.command not in COMMANDS:
        raise ConfigError(f"{field_}.command={ab.command!r}: must be one of {', '.join(COMMANDS)}")
    if ab.kind not in KINDS:
        raise ConfigError(f"{field_}.kind={ab.kind!r}: must be one of {', '.join(KINDS)}")
    for key in ("seeds", "eval_episodes"):
        v = ab.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "seeds" else 0):
            raise ConfigError(
                f"{field_}.{key}={v!r}: must be an integer >= {1 if key == 'seeds' else 0}"
            )
    if not ab.grid:
        raise ConfigError(f"{field_}.grid: needs at least one factor with a list of values")
    for key, values in ab.grid.items():
        if not OmegaConf.is_list(values) or len(values) == 0:
            raise ConfigError(f"{field_}.grid.{key}: must be a non-empty list of values")
    validate_compare(f"{field_}.compare", ab, _preset_grid(ab, name))
    config_name, module_name = COMMANDS[ab.command]
    module = importlib.import_module(module_name)
    depends = ab.get("checkpoint_from") is not None
    for cell in cells(ab):
        for seed in range(int(ab.seeds)):
            sub = compose(
                config_name, cell_overrides(ab, list(cfg.overrides), cell, int(cfg.seed) + seed)
            )
            with open_dict(sub):  # `auto` look-ups under the ablation's runs dir, as in the run
                sub.paths.runs_dir = cfg.paths.runs_dir
            if not depends:  # a checkpoint another study has yet to write cannot be checked now
                module.validate(sub)


def validate(cfg: DictConfig) -> None:
    jobs = OmegaConf.select(cfg, "ablate.jobs")
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"ablate.jobs={jobs!r}: must be an integer >= 1 (runs at a time)")
    per_job = OmegaConf.select(cfg, "ablate.threads")
    if per_job is not None and (
        isinstance(per_job, bool) or not isinstance(per_job, int) or per_job < 1
    ):
        raise ConfigError(
            f"ablate.threads={per_job!r}: must be null (the cores shared between the jobs) "
            "or an integer >= 1 (torch threads of each run)"
        )
    order = OmegaConf.select(cfg, "ablate.order")
    if order not in ORDERS:
        raise ConfigError(
            f"ablate.order={order!r}: must be one of {', '.join(ORDERS)} (the order runs start in)"
        )
    require_number(cfg, "ablate.ci", 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    require_int(cfg, "ablate.bootstrap_reps", minimum=1)
    validate_launcher(cfg)
    if cfg.get("resume"):
        _check_resume(cfg)
    for override in cfg.get("overrides") or []:
        key = str(override).split("=", 1)[0].lstrip("+~")
        if key == "demos" or key.startswith("demos."):  # train-tagil's old name of dataset.*
            new = "dataset" + key[len("demos") :].replace(".synthetic.", ".synth.")
            raise ConfigError(
                f"{key}: demos.* is deprecated and reaches no train-gaze cell; use {new}"
            )
    ab = cfg.ablation
    _check_overrides_miss_the_grid(cfg)
    _validate_checkpoint_from(ab)
    selected = _validate_selected(cfg)
    with composer() as compose:
        for name, study in _studies(ab):
            if selected is None or name in selected:
                _validate_study(name, study, cfg, compose)


def _check_overrides_miss_the_grid(cfg: DictConfig) -> None:
    """An override of every cell (`overrides`, or a plain key on the command line) that sets a
    factor of a study's grid would be replaced in each cell by the cell's own value: say so,
    and how to change the factor's values instead."""
    for override in cfg.get("overrides") or []:
        key = str(override).split("=", 1)[0].lstrip("+~")
        for name, study in _studies(cfg.ablation):
            grid = study.get("grid") or {}
            if key in grid:
                where = "ablation" if name == "main" else f"ablation.studies.{name}"
                factors = ", ".join(f"{k}: [...]" for k in grid)
                raise ConfigError(
                    f"{override}: {key} is a factor of this preset's grid (study {name}), and "
                    f"each cell sets its own; to change its values, give the grid: "
                    f"'{where}.grid={{{factors}}}'"
                )


def _validate_checkpoint_from(ab: DictConfig) -> None:
    """`checkpoint_from: {key, study, cell: {...}}` or `{key, study, factor, cells: {value:
    {...}}}`: the study runs first and each named cell is one of its grid's."""
    src = ab.get("checkpoint_from")
    if src is None:
        return
    field_ = "ablation.checkpoint_from"
    studies = dict(_studies(ab)[:-1])
    if not src.get("key"):
        raise ConfigError(f"{field_}.key: must name the override to set, e.g. gaze.checkpoint")
    if str(src.get("study")) not in studies:
        raise ConfigError(
            f"{field_}.study={src.get('study')!r}: must be one of the studies that run first "
            f"({', '.join(studies) or 'none'})"
        )
    source = studies[str(src.study)]
    if src.get("cells") is not None:
        factor = str(src.get("factor"))
        values = [_fmt(v) for v in ab.grid.get(factor) or []]
        if not values:
            raise ConfigError(
                f"{field_}.factor={src.get('factor')!r}: must be a factor of the grid "
                f"({', '.join(map(str, ab.grid))})"
            )
        for value, cell in src.cells.items():
            if _fmt(value) not in values:
                raise ConfigError(
                    f"{field_}.cells.{value}: not a value of {factor} ({', '.join(values)})"
                )
            _check_source_cell(f"{field_}.cells.{value}", cell, source, str(src.study))
    elif src.get("cell") is not None:
        _check_source_cell(f"{field_}.cell", src.cell, source, str(src.study))
    else:
        raise ConfigError(f"{field_}: needs cell: {{...}} or factor: and cells: {{value: {{...}}}}")


def _check_source_cell(field_: str, cell: Any, source: DictConfig, name: str) -> None:
    if not OmegaConf.is_dict(cell) or not cell:
        raise ConfigError(
            f"{field_}: must map factors of study {name} to values, e.g. {{model: tgaze}}"
        )
    for key, value in cell.items():
        values = [_fmt(v) for v in source.grid.get(str(key)) or []]
        if _fmt(value) not in values:
            raise ConfigError(
                f"{field_}: {key}={_fmt(value)} is not a cell of study {name} "
                f"(its grid: {', '.join(f'{k}={list(v)}' for k, v in source.grid.items())})"
            )


def _plain(node: Any) -> Any:
    """A config node (or a leaf) as plain, resolved Python data, for comparing two configs."""
    return OmegaConf.to_container(OmegaConf.create({"v": node}), resolve=True)["v"]


def _preset_name(name: Any) -> str:
    """An ablation preset's current name (a run made under an old name is that preset)."""
    return RENAMED_OPTIONS["ablation"].get(str(name), str(name))


def _check_resume(cfg: DictConfig) -> None:
    """`resume=` must name an ablate run dir of this very preset, overrides and seed."""
    value = str(cfg.resume)
    path = Path(value).expanduser()
    if not path.is_dir():
        what = "a file, not a directory" if path.exists() else "no such directory"
        raise ConfigError(f"resume={value}: {what} (an ablate run dir)")
    stored_file = path / ".hydra" / "config.yaml"
    if not stored_file.is_file():
        raise ConfigError(f"resume={value}: not an ablate run dir (no .hydra/config.yaml)")
    try:
        stored = OmegaConf.load(stored_file)
    except Exception as e:  # yaml's parser errors, OmegaConf's
        raise ConfigError(
            f"resume={value}: {stored_file} is not a readable config ({one_line(str(e))[:120]})"
        ) from e
    if not isinstance(stored, DictConfig):
        raise ConfigError(f"resume={value}: {stored_file} is not an ablate run's config (a list)")
    if stored.get("task_name") != "ablate":
        raise ConfigError(
            f"resume={value}: a {stored.get('task_name')} run dir, not an ablate run dir"
        )
    if not isinstance(stored.get("ablation"), DictConfig):
        raise ConfigError(
            f"resume={value}: {stored_file} is not an ablate run's config (no ablation: mapping)"
        )
    stored_name = _preset_name(stored.ablation.name)
    if stored_name != str(cfg.ablation.name):
        raise ConfigError(
            f"resume={value}: that run is ablation={stored.ablation.name}, not ablation={cfg.ablation.name}; "
            "resume it without ablation=, or start a new ablation"
        )
    for key in ("ablation", "overrides", "seed"):
        theirs = _plain(stored[key])
        if key == "ablation":  # a run made under a preset's old name is that preset
            theirs = {**theirs, "name": stored_name}
        ours = _plain(cfg[key])
        if theirs != ours:
            raise ConfigError(
                f"resume={value}: its {key} ({_short(theirs)}) differ from this command's ({_short(ours)}); "
                "a resumed ablation must run the same grid"
            )
    for _, _, jobs in _all_jobs(cfg, path):
        for job in jobs:
            record_file = job.dir / JOB_FILE
            if not (job.dir / "summary.json").is_file() or not record_file.is_file():
                continue
            rec = json.loads(record_file.read_text())
            if (rec["study"], rec["cell"], rec["seed"]) != (job.study, job.cell, job.seed):
                raise ConfigError(
                    f"resume={value}: run {job.index} there is {rec['study']} {rec['cell']} seed {rec['seed']}, "
                    f"this grid's is {job.study} {job.cell} seed {job.seed}"
                )


def _short(value: Any, width: int = 80) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= width else text[: width - 3] + "..."


def resume_args(args: list[str]) -> list[str]:
    """`gazebench ablate resume=<dir>`: that run's stored overrides (those not given again) and
    Hydra's run dir set to <dir>, so the resumed ablation writes into the same dir. Its own
    record goes to `<dir>/.hydra_resume/`; the original `.hydra/` is kept."""
    value = next((a.split("=", 1)[1] for a in args if a.startswith("resume=")), None)
    if not value:
        return args
    path = Path(value).expanduser()
    stored_file = path / ".hydra" / "overrides.yaml"

    def key(a: str) -> str:
        return a.split("=", 1)[0].lstrip("+~")

    given = {key(a) for a in args if "=" in a}
    stored = []
    if stored_file.is_file() and is_ablate_dir(path):
        try:
            stored = [str(o) for o in OmegaConf.load(stored_file)]
        except Exception:  # an unreadable record: validate() names the dir
            stored = []

    def overridden(k: str) -> bool:  # `ablation=x` given again replaces `ablation.grid=...` too
        return any(k == g or k.startswith(g + ".") for g in given)

    kept = [
        o for o in stored if "=" in o and not overridden(key(o)) and not key(o).startswith("hydra")
    ]
    quoted = str(path.resolve()).replace("'", "\\'")
    return [*kept, *args, f"hydra.run.dir='{quoted}'", "hydra.output_subdir=.hydra_resume"]


# -- running -------------------------------------------------------------------------------------
def run(cfg: DictConfig) -> dict[str, Any]:
    from gazebench.runtime.machine import machine_info
    from gazebench.runtime.provenance import git_commit

    ab = cfg.ablation
    started = time.perf_counter()
    resumed = bool(cfg.get("resume"))
    run_dir = Path(str(cfg.resume)).expanduser() if resumed else Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    with open_dict(cfg):
        cfg.paths.output_dir = str(run_dir)
    opts = cfg.ablate
    plan = _all_jobs(cfg, run_dir)
    total = sum(len(jobs) for _, _, jobs in plan)
    pending = [j for _, _, jobs in plan for j in jobs if not _finished(j.dir, j.evaluate)]
    machine = machine_info()
    # what the runs an earlier session finished took, on this machine: the runs left are reckoned by it
    times = from_runs(
        ((_key(j), j.dir) for _, _, jobs in plan for j in jobs if _finished(j.dir, j.evaluate)),
        machine,
    )
    width = min(int(opts.jobs), max(1, len(pending)))
    executor = None
    if opts.launcher == "local":
        threads = threads_per_job(opts.get("threads"), width)
    else:  # each submitit job has its own CPUs: ablate.threads, or slurm.cpus_per_task
        threads = int(opts.get("threads") or opts.slurm.cpus_per_task)
        executor = make_executor(cfg, run_dir, threads)
    biggest = max(len(jobs) for _, _, jobs in plan)
    if int(opts.jobs) > biggest:
        log.warning(
            "ablate.jobs=%d is more than the %d runs of the largest study: at most %d run at a time",
            int(opts.jobs),
            biggest,
            biggest,
        )
    if resumed:
        print(
            f"ablate {ab.name}: resuming {run_dir}: {total - len(pending)} of {total} runs finished, "
            f"{len(pending)} to run",
            flush=True,
        )

    with composer() as compose:
        # the estimate times a warm-up here: it says nothing of a cluster's nodes and queue
        local = opts.launcher == "local"
        estimate = (
            _estimate(cfg, plan, pending, compose, width, threads, times)
            if opts.estimate and local
            else None
        )
        if opts.estimate and not local:
            log.info("ablate: no wall-time estimate: the runs execute as %s jobs", opts.launcher)
        start_record = _write_start(run_dir, cfg, estimate, resumed, git_commit(), machine)
        summary: dict[str, Any] = {}
        done: dict[str, list[dict[str, Any]]] = {}
        progress = _Progress(pending, width, started, times)
        for name, study, jobs in plan:
            for job in jobs:
                source = _source_cell(study, job.cell)
                if source is not None:
                    key = str(study.checkpoint_from.key)
                    job.overrides = [
                        *job.overrides,
                        f"{key}={_source_run(study, done, job.seed, source)}",
                    ]
            todo = run_order([j for j in jobs if not _finished(j.dir, j.evaluate)], opts.order)
            failures = _run_jobs(
                todo,
                lambda j, study=study: _prepare(j, study, cfg, compose, run_dir, threads, width),
                width,
                progress,
                executor,
            )
            if failures:
                first = failures[0]
                print(
                    f"gazebench: error: ablate {ab.name}: {len(failures)} of {len(jobs)} runs of study "
                    f"{name} failed (run {first[0]}: {first[1]}); the finished runs are kept: "
                    f"gazebench ablate resume={run_dir}",
                    file=sys.stderr,
                    flush=True,
                )
                raise SystemExit(1)
            summary[name] = summarise_study(name, study, cfg.ablation, opts, [run_dir], run_dir)
            done[name] = summary[name].pop("rows")

    wall_s = time.perf_counter() - started
    est_s = estimate["wall_s"] if estimate else None
    print(
        f"ablate {ab.name}: wall time {hms(wall_s)}"
        + (f" (estimated {hms(est_s)})" if est_s is not None else "")
        + f", {len(pending)} runs here, {total - len(pending)} finished before",
        flush=True,
    )
    main = summary.get("main") or summary[plan[-1][0]]  # ablate.studies may leave main out
    result = {
        "ablation": str(ab.name),
        "cells": len(cells(ab)),
        "runs": total,
        "table": main["table"],
        "studies": summary,
    }
    write_summary(
        cfg,
        {"cells": len(cells(ab)), "runs": total},
        studies=summary,
        wall_s=wall_s,
        estimated_wall_s=est_s,
        estimate=estimate,
        jobs=width,
        threads_per_job=threads,
        runs_this_session=len(pending),
        resumed=resumed,
        git_commit=start_record["git_commit"],
        command_line=start_record["command_line"],
        sessions=start_record["sessions"],
    )
    return result


def hms(seconds: float | None) -> str:
    if seconds is None or not math.isfinite(seconds):
        return "n/a"
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def command_line(argv: list[str]) -> str:
    """The command as typed again: `gazebench <command> <args>` from a task's sys.argv."""
    import shlex

    prog = Path(argv[0]).name if argv else "gazebench"
    command = prog.removeprefix("gazebench-") if prog.startswith("gazebench-") else None
    head = ["gazebench", command] if command else [prog]
    return " ".join([*head, *(shlex.quote(a) for a in argv[1:])])


def _write_start(
    run_dir: Path,
    cfg: DictConfig,
    estimate: dict | None,
    resumed: bool,
    commit: str | None,
    machine: dict,
) -> dict[str, Any]:
    """ablate.json: what ran where, written before the first run (a killed ablation has it too)."""
    path = run_dir / START_FILE
    record = json.loads(path.read_text()) if resumed and path.is_file() else {}
    session = {
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "command_line": command_line(sys.argv),
        "git_commit": commit,
        "machine": machine,
        "estimate": estimate,
        "resumed": resumed,
    }
    record.setdefault("ablation", str(cfg.ablation.name))
    record.setdefault("command_line", session["command_line"])
    record["git_commit"] = commit
    record["machine"] = machine
    record["sessions"] = [*record.get("sessions", []), session]
    write_json_atomic(path, record)
    return record


class _Progress:
    """One line per finished run: how many are left and about how long they take, each run left
    reckoned at its cell's (else its study's) mean time so far (`run_times`)."""

    def __init__(self, pending: list[Job], width: int, started: float, times: RunTimes) -> None:
        self.width, self.started, self.times = width, started, times
        self.total, self.done = len(pending), 0
        self.left = {j.index: _key(j) for j in pending}

    def finished(self, job: int, seconds: float) -> None:
        self.done += 1
        key = self.left.pop(job, None)
        if key is not None:
            self.times.add(key, seconds)
        serial, _, untimed = self.times.remaining(self.left.values())
        log.info(
            "ablate: run %d done in %.0f s (%d of %d); elapsed %s, about %s left%s",
            job,
            seconds,
            self.done,
            self.total,
            hms(time.perf_counter() - self.started),
            hms(serial / self.width),
            f" and {untimed} runs of studies not yet timed" if untimed else "",
        )


def _key(job: Job) -> Key:
    return cell_key(job.study, job.cell)


def _source_cell(study: DictConfig, cell: dict[str, Any]) -> DictConfig | None:
    """The cell of `checkpoint_from.study` whose run a cell of `study` reads: `checkpoint_from.cell`
    for every cell, or `checkpoint_from.cells[<the cell's value of checkpoint_from.factor>]`
    (a value not listed reads none, e.g. TAGIL's bc cells). None without checkpoint_from."""
    src = study.get("checkpoint_from")
    if src is None:
        return None
    if src.get("cells") is None:
        return src.cell
    return src.cells.get(_fmt(cell.get(str(src.factor))))


def _source_run(
    study: DictConfig, done: dict[str, list[dict]], seed: int, source: DictConfig
) -> str:
    """The run dir of `checkpoint_from.study`'s cell matching `source`, same seed."""
    src = study.checkpoint_from
    want = {str(k): _fmt(v) for k, v in source.items()}
    rows = [r for r in done[str(src.study)] if all(_fmt(r.get(k)) == v for k, v in want.items())]
    same_seed = [r for r in rows if r["seed"] == seed] or rows
    if not same_seed:
        raise ConfigError(
            f"ablation checkpoint_from: no run of study {src.study!r} matches {dict(want)}"
        )
    return str(same_seed[0]["run_dir"])


def threads_per_job(setting: int | None, width: int, cores: int | None = None) -> int:
    """Each run's share of torch threads: `ablate.threads`, or (null) the cores split between
    the `width` runs at a time."""
    if setting is not None:
        return int(setting)
    return max(1, (cores or os.cpu_count() or 1) // width)


def _threads(value: Any, per_job: int) -> int:
    """A run's torch threads: its own setting (null = all cores), at most its share of cores."""
    return per_job if value is None else min(int(value), per_job)


def _prepare(
    job: Job,
    study: DictConfig,
    cfg: DictConfig,
    compose,
    run_dir: Path,
    threads: int,
    width: int,
) -> dict[str, Any]:
    """Make the run's dir ready and return what a worker needs to run it (picklable).

    A dir left by a run that did not finish is moved to `.unfinished/`; a finished training
    run whose eval did not finish keeps its training and reruns only the eval.
    """
    config_name, module_name = COMMANDS[study.command]
    train_done = (job.dir / "summary.json").is_file()
    if job.dir.exists() and not train_done:
        aside = run_dir / UNFINISHED_DIR / f"{job.index}-{time.strftime('%Y%m%d-%H%M%S')}"
        aside.parent.mkdir(parents=True, exist_ok=True)
        n = 0
        while aside.exists():
            n += 1
            aside = aside.with_name(f"{aside.name.split('.')[0]}.{n}")
        job.dir.rename(aside)
        log.info("ablate: run %d did not finish; its dir moved to %s", job.index, aside)
    if train_done and (job.dir / "eval").exists():
        shutil.rmtree(job.dir / "eval")
    sub = compose(config_name, job.overrides)
    with open_dict(sub):
        sub.paths.output_dir = str(job.dir)
        sub.paths.runs_dir = cfg.paths.runs_dir  # caches and `auto` look-ups as the ablation's
        key = THREAD_KEYS[study.command]
        OmegaConf.update(sub, key, _threads(OmegaConf.select(sub, key), threads))
        if width > 1 and OmegaConf.select(sub, "train.progress") is not None:
            sub.train.progress = False  # several progress bars in one terminal are unreadable
    if not train_done:
        _record(job.dir, sub, job.overrides)
        write_json_atomic(
            job.dir / JOB_FILE,
            {
                "job": job.index,
                "study": job.study,
                "cell": job.cell,
                "seed": job.seed,
                "command": str(study.command),
            },
        )
    ev = None
    if job.evaluate:
        ev = compose(
            "eval",
            [f"checkpoint={job.dir}", f"episodes={int(study.eval_episodes)}", f"seed={job.seed}"],
        )
        with open_dict(ev):
            ev.paths.output_dir = str(job.dir / "eval")
            ev.threads = OmegaConf.select(sub, key)  # the run's own thread count
    log.info(
        "ablate %s/%s: run %d, seed %d: %s",
        cfg.ablation.name,
        job.study,
        job.index,
        job.seed,
        job.cell,
    )
    return {
        "job": job.index,
        "dir": str(job.dir),
        "module": module_name,
        "log_name": str(study.command),
        "train": None if train_done else OmegaConf.to_container(sub, resolve=False),
        "eval": None if ev is None else OmegaConf.to_container(ev, resolve=False),
    }


def run_job(spec: dict[str, Any]) -> float:
    """Train (unless already done) and eval one run, in this process; returns its seconds.

    The same function runs in-process (ablate.jobs=1) and in a spawned worker. Its log also
    goes to `<run dir>/<command>.log`.
    """
    from gazebench.runtime.rundir import register_resolvers

    register_resolvers()
    t0 = time.perf_counter()
    job_dir = Path(spec["dir"])
    job_dir.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(job_dir / f"{spec['log_name']}.log")
    handler.setFormatter(logging.Formatter("[%(asctime)s][%(levelname)s] %(message)s", "%H:%M:%S"))
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        if spec["train"] is not None:
            from gazebench.runtime.hydra_entry import write_run_config

            train_cfg = OmegaConf.create(spec["train"])
            importlib.import_module(spec["module"]).run(train_cfg)
            write_run_config(train_cfg)  # the config as run (auto values resolved), as the CLI
        if spec["eval"] is not None:
            from gazebench.tasks import evaluate

            evaluate.run(OmegaConf.create(spec["eval"]))
    finally:
        root.removeHandler(handler)
        handler.close()
    return time.perf_counter() - t0


def _job_process_setup(log_prefix: str) -> None:
    """What a run's own process does first: import torch and torch._dynamo before any MuJoCo
    EGL context (CUDA torch segfaults otherwise), import gazebench (sets MUJOCO_GL), log."""
    import torch  # noqa: F401
    import torch._dynamo  # noqa: F401

    import gazebench  # noqa: F401

    logging.basicConfig(
        level=logging.INFO,
        format=f"[%(asctime)s][%(levelname)s]{log_prefix} %(message)s",
        datefmt="%H:%M:%S",
    )
    logging.getLogger("OpenGL").setLevel(logging.WARNING)


def run_submitted_job(spec: dict[str, Any]) -> float:
    """`run_job` in a submitit job's own process (a Slurm node's, or submitit's local one)."""
    _job_process_setup("")
    return run_job(spec)


def _worker_init(parent: int) -> None:
    """A spawned worker: dies with the ablation (SIGKILL included), then sets up as a job."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the ablation died before prctl took effect
        os._exit(1)
    _job_process_setup(f"[worker {os.getpid()}]")


def _run_jobs(
    jobs: list[Job],
    prepare: Callable[[Job], dict[str, Any]],
    width: int,
    progress: _Progress,
    executor: Any = None,
) -> list[tuple[int, str]]:
    """Run the jobs `width` at a time, each prepared just before it starts (so a killed
    ablation leaves no dirs of runs that never started); returns (run, error) of failures.
    With a submitit `executor` (ablate.launcher=slurm|submitit_local) each is a submitit job."""
    if executor is not None:
        return run_on_executor(executor, jobs, prepare, run_submitted_job, width, progress.finished)
    failures: list[tuple[int, str]] = []
    queue = list(jobs)
    if width <= 1 or len(queue) <= 1:
        for job in queue:
            try:
                seconds = run_job(prepare(job))
            except Exception as e:  # one failed run must not lose the others
                log.exception("ablate: run %d failed", job.index)
                failures.append((job.index, _error_line(e)))
                continue
            progress.finished(job.index, seconds)
        return failures
    import multiprocessing

    with ProcessPoolExecutor(
        max_workers=min(width, len(queue)),
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    ) as pool:
        running: dict[Future, Job] = {}

        def submit_next() -> None:
            job = queue.pop(0)
            running[pool.submit(run_job, prepare(job))] = job

        try:
            while queue and len(running) < width:
                submit_next()
            while running:
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in finished:
                    job = running.pop(fut)
                    try:
                        progress.finished(job.index, fut.result())
                    except Exception as e:
                        log.error("ablate: run %d failed: %s", job.index, _error_line(e))
                        failures.append((job.index, _error_line(e)))
                    if queue:
                        submit_next()
        except BaseException:
            # Ctrl-C reaches the workers too: PPO finishes its update and checkpoints
            pool.shutdown(wait=True, cancel_futures=True)
            raise
    return sorted(failures)


def _error_line(e: BaseException) -> str:
    from gazebench.runtime.errors import one_line

    return one_line(f"{type(e).__name__}: {e}")


def _record(job_dir: Path, cfg: DictConfig, overrides: list[str]) -> None:
    hydra_dir = job_dir / ".hydra"
    hydra_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, hydra_dir / "config.yaml")
    OmegaConf.save(OmegaConf.create(overrides), hydra_dir / "overrides.yaml")


# -- the estimate --------------------------------------------------------------------------------
def _estimate(
    cfg: DictConfig,
    plan: list[tuple[str, DictConfig, list[Job]]],
    pending: list[Job],
    compose,
    width: int,
    threads: int,
    times: RunTimes,
) -> dict[str, Any] | None:
    """Estimated wall time of the pending runs, printed before the first one starts.

    A warm-up of the first pending train-ppo run's config (`measure_ppo_rate`) gives its
    start-up seconds and frames/s at the runs' thread count. A run then costs start-up plus
    train.total_frames at the training rate, and, with an eval, the eval's start-up plus at
    most episodes × env.max_steps frames at the collection rate. Runs of other commands
    (train-gaze, train-tagil: epochs, early stopping) have no frame rate: each is reckoned at
    the mean time of the finished runs of its cell, else of its study, on this machine (a
    resumed ablation's: `run_times`); those of a study with none are not counted, and the line
    says how many. With N runs at a time the sum is divided by N (the best case).
    """
    todo = {j.index for j in pending}
    train_frames = eval_frames = train_runs = eval_runs = 0
    unrated: dict[str, int] = {}
    reckoned: dict[str, int] = {}
    reckoned_keys: list[Key] = []
    first = first_eval = None
    for _, study, jobs in plan:
        for job in jobs:
            if job.index not in todo:
                continue
            if study.command != "train-ppo":
                counts = unrated if times.expected(_key(job)) is None else reckoned
                counts[str(study.command)] = counts.get(str(study.command), 0) + 1
                if counts is reckoned:
                    reckoned_keys.append(_key(job))
                continue
            sub = compose(COMMANDS["train-ppo"][0], job.overrides)
            with open_dict(sub):
                sub.paths.runs_dir = cfg.paths.runs_dir  # gaze `auto` look-ups, caches
            first = first or sub
            if not (job.dir / "summary.json").is_file():
                train_frames += int(sub.train.total_frames)
                train_runs += 1
            if job.evaluate:
                eval_frames += int(study.eval_episodes) * int(sub.env.max_steps)
                eval_runs += 1
                if first_eval is None:
                    first_eval = compose("eval", ["checkpoint=warmup", f"seed={job.seed}"])
    not_counted = (
        f"{sum(unrated.values())} {'/'.join(unrated)} runs not counted (no finished run of their "
        "study on this machine yet)"
        if unrated
        else ""
    )
    if first is None and not reckoned:
        if unrated:
            print(
                f"ablate {cfg.ablation.name}: {len(pending)} runs ({', '.join(unrated)}); no frame "
                "rate to estimate their wall time from, and no finished run of their study on "
                "this machine",
                flush=True,
            )
        return None
    parts, est = [], {}
    serial_s, _, _ = times.remaining(reckoned_keys)
    if first is not None:
        rate = measure_ppo_rate(first, threads, first_eval)
        serial_s += (
            train_runs * rate["train_startup_s"]
            + train_frames / rate["train_fps"]
            + eval_runs * rate.get("eval_startup_s", 0.0)
            + eval_frames / rate["collect_fps"]
        )
        est.update(train_frames=train_frames, eval_frames_max=eval_frames, **rate)
        parts.append(
            f"{train_frames} train frames at {rate['train_fps']:.0f} frames/s, at most "
            f"{eval_frames} eval frames at {rate['collect_fps']:.0f} frames/s, "
            f"{rate['train_startup_s']:.1f} s start-up a run (from a {rate['warmup_s']:.1f} s warm-up)"
        )
    if reckoned:
        per_cell = times.per_cell(dict.fromkeys(reckoned_keys))
        est["from_finished_runs"] = {"runs": len(reckoned_keys), "seconds_per_run": per_cell}
        cells_text = ", ".join(f"{cell} {hms(s)}" for cell, s in per_cell.items())
        parts.append(
            f"{len(reckoned_keys)} {'/'.join(reckoned)} runs at the mean time of the finished runs "
            f"of their cell (or study) on this machine: {cells_text}"
        )
    if not_counted:
        parts.append(not_counted)
    wall_s = serial_s / width
    est = {
        "wall_s": wall_s,
        "jobs": width,
        "threads_per_job": threads,
        "runs_not_counted": unrated,
        **est,
    }
    print(
        f"ablate {cfg.ablation.name}: {len(pending)} runs, {width} at a time; estimated wall time "
        f"{hms(wall_s)}: {'; '.join(parts)}",
        flush=True,
    )
    return est


def measure_ppo_rate(
    cfg: DictConfig, threads: int, eval_cfg: DictConfig | None = None
) -> dict[str, float]:
    """Start-up seconds and frames/s of this train-ppo config, from a real train-ppo run of
    three short updates in a temporary dir (the first one, which pays for oneDNN and the
    allocator, is not timed) and, with `eval_cfg`, a one-episode eval of its checkpoint.

    The rollout is shortened to what one minibatch needs: the per-frame cost of an update
    depends on the minibatch size and epochs, not on the rollout length.
    """
    from gazebench.runtime.metrics_log import read_metrics
    from gazebench.tasks import train_ppo

    t0 = time.perf_counter()
    n_envs = int(cfg.env.num_envs)
    rollout = max(
        math.ceil(int(cfg.algo.minibatch_size) / n_envs), min(32, int(cfg.algo.rollout_steps))
    )
    frames = n_envs * rollout
    tmp = Path(tempfile.mkdtemp(prefix="gazebench-ablate-warmup-"))
    root = logging.getLogger()
    level = root.level
    root.setLevel(logging.WARNING)  # the warm-up's own log lines are noise here
    try:
        w = cfg.copy()
        with open_dict(w):
            w.paths.output_dir = str(tmp)
            w.resume = None
            w.algo.rollout_steps = rollout
            w.train.total_frames = 3 * frames
            w.train.threads = _threads(w.train.threads, threads)
            w.train.progress = False
            w.train.tensorboard = False
            w.train.checkpoint_every_updates = 10**6
        train_ppo.run(w)
        train_s = time.perf_counter() - t0
        rows = read_metrics(tmp / "metrics.jsonl")
        train_fps = float(np.median([r["time/fps"] for r in rows[1:]]))
        collect_fps = float(np.median([frames / r["time/collect_s"] for r in rows[1:]]))
        out = {
            "train_fps": train_fps,
            "collect_fps": collect_fps,
            # everything but the frames themselves: building envs and nets, the first update's
            # one-off costs, checkpoints and summary
            "train_startup_s": max(0.0, train_s - 3 * frames / train_fps),
            "warmup_frames": 3 * frames,
        }
        if eval_cfg is not None:
            ev = eval_cfg.copy()
            with open_dict(ev):
                ev.checkpoint = str(tmp)
                ev.episodes = 1
                ev.threads = w.train.threads
                ev.paths.output_dir = str(tmp / "eval")
                ev.paths.runs_dir = cfg.paths.runs_dir
            from gazebench.tasks import evaluate

            t1 = time.perf_counter()
            with _quiet_stdout():
                evaluate.run(ev)
            eval_s = time.perf_counter() - t1
            eps = json.loads((tmp / "eval" / "eval.json").read_text())["episodes"]
            steps = sum(float(e["length"]) for e in eps)
            out["eval_startup_s"] = max(0.0, eval_s - steps / collect_fps)
    finally:
        root.setLevel(level)
        shutil.rmtree(tmp, ignore_errors=True)
    out["warmup_s"] = time.perf_counter() - t0
    return out


@contextmanager
def _quiet_stdout() -> Iterator[None]:
    """The warm-up eval's table is not a result: keep it off the terminal."""
    import io
    from contextlib import redirect_stdout

    with redirect_stdout(io.StringIO()):
        yield


# -- results -------------------------------------------------------------------------------------
def _metric(metrics: dict, key: str, split: str) -> float:
    """A preset names `eval/...` keys; with no held-out eval of PPO cells, the train window."""
    if split == "train" and key.startswith("eval/") and key not in metrics:
        key = "train/" + key[len("eval/") :]
    value = metrics.get(key, math.nan)
    return float(value) if isinstance(value, int | float) else math.nan


def load_rows(
    run_dir: Path, name: str, study: DictConfig
) -> tuple[list[dict[str, Any]], dict[int, dict[str, list[float]]]]:
    """The finished runs of study `name` under an ablate dir, read from disk: one row per run
    (job, seed, the cell's factors, each metric, run_dir), in run order, and each run's
    per-episode scores of the metrics eval.json has them for."""
    split, evaluates = _split(study), _evaluates(study)
    factors = [str(k) for k in study.grid]
    rows, episodes = [], {}
    dirs = [p for p in run_dir.iterdir() if p.is_dir() and p.name.isdigit()]
    for job_dir in sorted(dirs, key=lambda p: int(p.name)):
        record_file = job_dir / JOB_FILE
        if not record_file.is_file() or not _finished(job_dir, evaluates):
            continue
        rec = json.loads(record_file.read_text())
        if rec["study"] != name:
            continue
        source = job_dir / "eval" if evaluates else job_dir
        metrics = json.loads((source / "summary.json").read_text()).get("metrics") or {}
        row = {
            "job": int(rec["job"]),
            "seed": int(rec["seed"]),
            **{f: rec["cell"].get(f) for f in factors},
            **{k: _metric(metrics, str(v), split) for k, v in study.metrics.items()},
            "run_dir": str(job_dir),
        }
        rows.append(row)
        if evaluates and (job_dir / "eval" / "eval.json").is_file():
            eps = json.loads((job_dir / "eval" / "eval.json").read_text()).get("episodes") or []
            per = {}
            for k, v in study.metrics.items():
                fld = EPISODE_FIELDS.get(str(v))
                if fld and eps and all(fld in e for e in eps):
                    per[str(k)] = [float(e[fld]) for e in eps]
            episodes[row["run_dir"]] = per
    return rows, episodes


def pooled_rows(
    run_dirs: Sequence[Path], name: str, study: DictConfig
) -> tuple[list[dict[str, Any]], dict[str, dict[str, list[float]]]]:
    """load_rows of study `name` over several ablate dirs of one grid (`check_pool`), in order."""
    rows, episodes = [], {}
    for d in run_dirs:
        r, e = load_rows(Path(d), name, study)
        rows += r
        episodes.update(e)
    return rows, episodes


def summarise_study(
    name: str,
    study: DictConfig,
    ab: DictConfig,
    opts: DictConfig | dict,
    run_dirs: Sequence[Path],
    out_dir: Path,
    echo: bool = True,
) -> dict[str, Any]:
    """Tables, bar chart and learning curves of one study's finished runs, written to out_dir.
    `run_dirs`: the ablate dir, then any ablate dirs of its grid at other seeds, pooled.

    Returns rows, table, tests, runs and the files written ({} and no files with no runs).
    """
    opts = OmegaConf.create(dict(opts)) if not isinstance(opts, DictConfig) else opts
    ci, reps = float(opts.get("ci", 0.95)), int(opts.get("bootstrap_reps", 2000))
    rows, episodes = pooled_rows(run_dirs, name, study)
    if not rows:
        return {"rows": [], "table": [], "tests": [], "runs": 0, "files": {}}
    factors = [str(k) for k in study.grid]
    metrics = [str(m) for m in study.metrics]
    table = aggregate(rows, factors, metrics, episodes=episodes, ci=ci, reps=reps)
    baseline = {str(k): _fmt(v[0]) for k, v in study.grid.items()} if study.kind == "ofat" else None
    tests = comparisons(rows, factors, _compare_specs(study), ci=ci, reps=reps, baseline=baseline)
    stem = "ablation" if name == "main" else f"ablation_{name}"
    per_cell = [int(t["n"]) for t in table]  # finished seeds of each cell
    seeds = (
        f"{per_cell[0]}" if min(per_cell) == max(per_cell) else f"{min(per_cell)}-{max(per_cell)}"
    )
    title = (
        f"{ab.name}{'' if name == 'main' else ' / ' + name} "
        f"({study.command}, {_split(study)}, {seeds} seeds"
        + (f" pooled from {len(run_dirs)} ablate dirs" if len(run_dirs) > 1 else "")
        + ")"
    )
    paper = paper_column(study, table, factors)
    write_tables(
        out_dir,
        rows,
        table,
        factors,
        metrics,
        title=title,
        tests=tests,
        stem=stem,
        echo=echo,
        paper=paper,
    )
    plot(out_dir / f"{stem}.png", table, factors, metrics)
    curve_keys = opts.get("curves") or _default_curves(study)
    curves = plot_curves(
        out_dir, stem, rows, factors, [str(k) for k in curve_keys], str(study.command), ci, reps
    )
    files = {
        "md": f"{stem}.md",
        "csv": f"{stem}.csv",
        "bars": f"{stem}.png",
        "curves": curves,
    }
    return {
        "rows": rows,
        "table": table,
        "tests": tests,
        "runs": len(rows),
        "title": title,
        "factors": factors,
        "metrics": metrics,
        "files": files,
    }


def aggregate(
    rows: list[dict],
    factors: list[str],
    metrics: list[str],
    episodes: dict[int, dict[str, list[float]]] | None = None,
    ci: float = 0.95,
    reps: int = 2000,
) -> list[dict[str, Any]]:
    """One row per cell: each metric's mean and sample std over seeds (NaN std for one seed),
    the mean's stratified bootstrap CI, and the IQM over seeds × episodes with its CI.

    `episodes[run_dir][metric]` are a run's per-episode scores; runs without them count with
    their one final value.
    """
    from gazebench.algos.stats import interval_estimates, mean_std_table, score_matrix

    episodes = episodes or {}
    finite = [{**r, **{m: r[m] if np.isfinite(r[m]) else None for m in metrics}} for r in rows]
    table: list[dict[str, Any]] = []
    for m in metrics:
        for k, entry in enumerate(mean_std_table(finite, factors, m)):
            if len(table) <= k:
                table.append({**{f: entry[f] for f in factors}, "n": entry["n"]})
            key = tuple(_fmt(entry[f]) for f in factors)
            runs = [
                episodes.get(r["run_dir"], {}).get(m) or [r[m]]
                for r in rows
                if tuple(_fmt(r[f]) for f in factors) == key
            ]
            scores = score_matrix(runs)
            est = interval_estimates(scores, ci=ci, reps=reps)
            table[k]["n"] = max(table[k]["n"], entry["n"])
            table[k]["episodes"] = int(scores.shape[1]) if scores.shape[0] else 0
            table[k][f"{m}_mean"], table[k][f"{m}_std"] = entry["mean"], entry["std"]
            table[k][f"{m}_ci_lo"], table[k][f"{m}_ci_hi"] = est["mean_lo"], est["mean_hi"]
            table[k][f"{m}_iqm"] = est["iqm"]
            table[k][f"{m}_iqm_lo"], table[k][f"{m}_iqm_hi"] = est["iqm_lo"], est["iqm_hi"]
    return table


def significance(
    rows: list[dict],
    factors: list[str],
    ttest: DictConfig | dict,
    ci: float = 0.95,
    reps: int = 2000,
) -> list[dict[str, Any]]:
    """Welch's t-test and a bootstrap CI of the difference of `ttest.a` vs `ttest.b` on factor
    `ttest.factor`, per setting of the other factors (e.g. per game, as TAGIL's Table 2).

    With `by`, `by_a` and `by_b` (an interaction): (a - b at by=by_a) - (a - b at by=by_b), per
    setting of the factors other than those two, a contrast of four independent groups of
    seeds (`stats.contrast_test`: Welch-Satterthwaite t, bootstrap CI)."""
    from gazebench.algos.stats import contrast_test, difference_ci, seeds_for_power, welch_ttest

    metric, factor = str(ttest["metric"]), str(ttest["factor"])
    by = str(ttest["by"]) if ttest.get("by") is not None else None
    # each group: (side of `factor`, level of `by`), with its weight in the contrast
    sides = (
        [(ttest["a"], ttest["by_a"], 1), (ttest["b"], ttest["by_a"], -1)]
        + [(ttest["a"], ttest["by_b"], -1), (ttest["b"], ttest["by_b"], 1)]
        if by
        else [(ttest["a"], None, 1), (ttest["b"], None, -1)]
    )
    others = [f for f in factors if f not in (factor, by)]
    out = []
    for key in dict.fromkeys(tuple(r[f] for f in others) for r in rows):
        sel = [r for r in rows if tuple(r[f] for f in others) == key]

        def values(side: Any, level: Any, sel: list[dict] = sel) -> list[float]:
            vs = [
                r[metric]
                for r in sel
                if _fmt(r[factor]) == _fmt(side) and (by is None or _fmt(r[by]) == _fmt(level))
            ]
            return [float(v) for v in vs if v is not None and np.isfinite(v)]

        groups = [values(side, level) for side, level, _ in sides]
        weights = [w for *_, w in sides]
        if by:
            diff, lo, hi, t, p = contrast_test(groups, weights, ci=ci, reps=reps)
        else:
            a, b = groups
            t, p = welch_ttest(a, b) if len(a) > 1 and len(b) > 1 else (math.nan, math.nan)
            diff, lo, hi = difference_ci(a, b, ci=ci, reps=reps) if a and b else (math.nan,) * 3
        out.append(
            {
                **dict(zip(others, key, strict=True)),
                "factor": factor,
                "a": ttest["a"],
                "b": ttest["b"],
                **({"by": by, "by_a": ttest["by_a"], "by_b": ttest["by_b"]} if by else {}),
                "metric": metric,
                "t": t,
                "p": p,
                "diff": diff,
                "diff_lo": lo,
                "diff_hi": hi,
                **dict(zip(_COUNT_KEYS, map(len, groups), strict=False)),
                _POWER_KEY: seeds_for_power(groups, weights),
            }
        )
    return out


def comparisons(
    rows: list[dict],
    factors: list[str],
    specs: list[dict],
    ci: float = 0.95,
    reps: int = 2000,
    baseline: dict[str, str] | None = None,
) -> list[dict[str, Any]]:
    """Every named comparison of one table, with Holm–Bonferroni adjusted p-values over all.

    A grid compares the two values of a factor at each setting of the others; one factor at a
    time (`baseline`: each factor's first value) compares them with the others at baseline,
    the only setting where both were run."""
    from gazebench.algos.stats import holm

    def at_baseline(spec: dict) -> list[dict]:
        if baseline is None:
            return rows
        others = [f for f in factors if f != spec["factor"]]
        return [r for r in rows if all(_fmt(r[f]) == baseline[f] for f in others)]

    tests = [
        t
        for spec in specs
        for t in significance(at_baseline(spec), factors, spec, ci=ci, reps=reps)
    ]
    for t, adjusted in zip(tests, holm([t["p"] for t in tests]), strict=True):
        t["p_holm"] = adjusted
    return tests


def _num(v: float, digits: int = 3) -> str:
    return f"{v:.{digits}f}" if isinstance(v, int | float) and math.isfinite(v) else "n/a"


def _pm(t: dict, m: str) -> str:
    mean, std = t[f"{m}_mean"], t[f"{m}_std"]
    return f"{mean:.3f} ± {std:.3f}" if np.isfinite(std) else _num(mean)


def _ci(t: dict, m: str, lo: str = "ci_lo", hi: str = "ci_hi") -> str:
    a, b = t.get(f"{m}_{lo}", math.nan), t.get(f"{m}_{hi}", math.nan)
    return f"[{_num(a)}, {_num(b)}]" if np.isfinite(a) and np.isfinite(b) else "n/a"


def cell_label(cell: dict[str, Any], study: DictConfig, factors: list[str]) -> str:
    """How a preset's `paper.values` names a cell: for one-factor-at-a-time, `baseline` or the
    one `factor=value` that differs from it; for a grid, every `factor=value`, comma-joined."""
    if study.kind == "ofat":
        base = {str(k): _fmt(v[0]) for k, v in study.grid.items()}
        changed = [f"{f}={_fmt(cell[f])}" for f in factors if _fmt(cell[f]) != base[f]]
        return changed[0] if changed else "baseline"
    return ",".join(f"{f}={_fmt(cell[f])}" for f in factors)


def paper_column(
    study: DictConfig, table: list[dict], factors: list[str]
) -> tuple[str, list[str]] | None:
    """(header, one entry per table row) of the preset's `paper:` numbers, or None: the
    published figure of each cell, labelled as the paper's so nobody takes it for ours."""
    paper = study.get("paper")
    if not paper:
        return None
    values = {str(k): v for k, v in (paper.get("values") or {}).items()}
    labels = [cell_label(t, study, factors) for t in table]
    entries = [values.get(label) for label in labels]
    unmatched = sorted(set(values) - set(labels))
    if unmatched:  # cells left out of a narrowed grid, or a misspelt key
        log.info("paper values with no cell in this table: %s", ", ".join(unmatched))
    header = f"{paper.get('metric', '')} {paper.get('label', 'paper')}".strip()
    return header, ["" if v is None else _fmt(v) for v in entries]


def table_header(factors: list[str], metrics: list[str]) -> list[str]:
    cols = [*factors]
    for m in metrics:
        cols += [f"{m} mean ± std", f"{m} 95% CI", f"{m} IQM [95% CI]"]
    return [*cols, "seeds", "episodes"]


def table_cells(t: dict, factors: list[str], metrics: list[str]) -> list[str]:
    out = [_fmt(t[f]) for f in factors]
    for m in metrics:
        out += [_pm(t, m), _ci(t, m), f"{_num(t[f'{m}_iqm'])} {_ci(t, m, 'iqm_lo', 'iqm_hi')}"]
    return [*out, str(t["n"]), str(t.get("episodes", ""))]


def comparison_line(test: dict) -> str:
    """One comparison as a sentence: Welch's t, p, Holm's p and the difference's CI."""
    others = [
        k for k in test if k not in (*_TEST_KEYS, *_INTERACTION_KEYS, *_COUNT_KEYS, _POWER_KEY)
    ]
    where = ", ".join(f"{k}={_fmt(test[k])}" for k in others) or "all runs"
    if "by" in test:
        by = f"{test['by']}={_fmt(test['by_a'])}"
        return (
            f"Interaction, {test['metric']}: ({test['factor']}={_fmt(test['a'])} − "
            f"{_fmt(test['b'])} at {by}) − (the same at {test['by']}={_fmt(test['by_b'])}), "
            f"{where}: Welch-Satterthwaite t = {_num(test['t'])}, p = {_num(test['p'], 4)}, "
            f"Holm p = {_num(test.get('p_holm', math.nan), 4)}; difference {_num(test['diff'])} "
            f"[95% CI {_num(test['diff_lo'])}, {_num(test['diff_hi'])}] (n = {test['n_a']}, "
            f"{test['n_b']} and {test['n_a_by_b']}, {test['n_b_by_b']}){_power_note(test)}"
        )
    return (
        f"Welch t-test, {test['metric']}: {test['factor']}={_fmt(test['a'])} vs {_fmt(test['b'])}, "
        f"{where}: t = {_num(test['t'])}, p = {_num(test['p'], 4)}, "
        f"Holm p = {_num(test.get('p_holm', math.nan), 4)}; difference {_num(test['diff'])} "
        f"[95% CI {_num(test['diff_lo'])}, {_num(test['diff_hi'])}] (n = {test['n_a']}, {test['n_b']})"
        f"{_power_note(test)}"
    )


def _power_note(test: dict) -> str:
    """Where a comparison is not significant: the seeds a group that 80% power would need, were
    the observed difference the true one (`stats.seeds_for_power`; a planning figure)."""
    n, p = test.get(_POWER_KEY, math.nan), test.get("p", math.nan)
    if not (isinstance(p, float) and math.isfinite(p)) or p < 0.05:
        return ""
    if not (isinstance(n, int | float) and math.isfinite(n)):
        return "; 80% power at this difference: more than 1000 seeds a group"
    return f"; 80% power at this difference: {int(n)} seeds a group"


def write_tables(
    run_dir: Path,
    rows: list[dict],
    table: list[dict],
    factors: list[str],
    metrics: list[str],
    title: str,
    tests: list[dict] | None = None,
    stem: str = "ablation",
    echo: bool = True,
    paper: tuple[str, list[str]] | None = None,
) -> None:
    """The tables as CSV and markdown (and a rich table on stdout with `echo`); `paper` adds
    the published numbers as a last, labelled column."""
    tests = tests or []
    runs_csv = "runs.csv" if stem == "ablation" else f"runs_{stem.removeprefix('ablation_')}.csv"
    with (run_dir / runs_csv).open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    with (run_dir / f"{stem}.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    if tests:
        with (run_dir / f"{stem}_tests.csv").open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(dict.fromkeys(k for t in tests for k in t)))
            w.writeheader()
            w.writerows(tests)
    header = table_header(factors, metrics) + ([paper[0]] if paper else [])
    lines = [f"# {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for i, t in enumerate(table):
        row = table_cells(t, factors, metrics) + ([paper[1][i]] if paper else [])
        lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "CIs: percentile stratified bootstrap over seeds (rliable, Agarwal et al. 2021); "
        "IQM over seeds × eval episodes.",
    ]
    for test in tests:
        lines.append("\n" + comparison_line(test))
    (run_dir / f"{stem}.md").write_text("\n".join(lines) + "\n")
    if not echo:
        return

    from rich.console import Console
    from rich.table import Table

    rt = Table(title=title, caption="mean ± std [95% CI]; IQM over seeds × episodes")
    for h in [*factors, *metrics, "seeds"]:
        rt.add_column(h, justify="left" if h in factors else "right")
    for t in table:
        rt.add_row(
            *[_fmt(t[f]) for f in factors],
            *[f"{_pm(t, m)} {_ci(t, m)}\nIQM {_num(t[f'{m}_iqm'])}" for m in metrics],
            str(t["n"]),
        )
    Console(width=max(100, 12 * len(factors) + 34 * len(metrics) + 8)).print(rt)
    for test in tests:
        print(comparison_line(test))


def plot(path: Path, table: list[dict], factors: list[str], metrics: list[str]) -> None:
    """Bars of each cell's mean with its bootstrap CI (std where there is no CI), and its IQM."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [", ".join(f"{f.split('.')[-1]}={_fmt(t[f])}" for f in factors) for t in table]
    fig, axes = plt.subplots(
        1, len(metrics), figsize=(4 * len(metrics), 0.4 * len(labels) + 1.5), squeeze=False
    )
    ys = np.arange(len(labels))
    for ax, m in zip(axes[0], metrics, strict=True):
        means = np.array([t[f"{m}_mean"] for t in table], dtype=float)
        lo = np.array([t.get(f"{m}_ci_lo", math.nan) for t in table], dtype=float)
        hi = np.array([t.get(f"{m}_ci_hi", math.nan) for t in table], dtype=float)
        std = np.array([t[f"{m}_std"] for t in table], dtype=float)
        err = np.where(np.isfinite(lo), [means - lo, hi - means], [std, std])
        err = np.nan_to_num(np.clip(err, 0, None))
        ax.barh(ys, np.nan_to_num(means), xerr=err, color="tab:blue", alpha=0.8, capsize=3)
        iqm = np.array([t.get(f"{m}_iqm", math.nan) for t in table], dtype=float)
        ax.plot(iqm, ys, "D", color="tab:orange", markersize=4, label="IQM")
        ax.set_yticks(ys, labels if ax is axes[0][0] else [""] * len(labels), fontsize=8)
        ax.set_title(f"{m}: mean, 95% CI", fontsize=9)
        ax.invert_yaxis()
    axes[0][-1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _default_curves(study: DictConfig) -> list[str]:
    """The preset's metrics as logged during training: train/X and eval/X for each eval/X."""
    keys = []
    for v in study.metrics.values():
        v = str(v)
        if v.startswith("eval/"):
            keys.append("train/" + v[len("eval/") :])
        keys.append(v)
    return list(dict.fromkeys(keys))


def _read_curve(run_dir: Path, key: str) -> dict[int, float]:
    from gazebench.runtime.metrics_log import read_metrics

    path = run_dir / "metrics.jsonl"
    if not path.is_file():
        return {}
    out = {}
    for row in read_metrics(path):
        if key in row:
            v = row[key]
            out[int(row["step"])] = math.nan if v is None else float(v)
    return out


def plot_curves(
    out_dir: Path,
    stem: str,
    rows: list[dict],
    factors: list[str],
    keys: list[str],
    command: str,
    ci: float = 0.95,
    reps: int = 1000,
) -> list[str]:
    """One PNG per metrics.jsonl key: per cell the mean over seeds and a shaded bootstrap CI.
    Keys no run logged are skipped; returns the file names written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from gazebench.algos.stats import bootstrap_band
    from gazebench.runtime.rundir import sanitize

    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault(tuple(_fmt(r[f]) for f in factors), []).append(r)
    written = []
    for key in keys:
        series = {g: [_read_curve(Path(r["run_dir"]), key) for r in rs] for g, rs in groups.items()}
        if not any(np.isfinite(v) for runs in series.values() for c in runs for v in c.values()):
            continue
        fig, ax = plt.subplots(figsize=(7, 4))
        for g, curves in series.items():
            steps = sorted({s for c in curves for s in c})
            if not steps:
                continue
            m = np.array([[c.get(s, math.nan) for s in steps] for c in curves])
            mean, lo, hi = bootstrap_band(m, ci=ci, reps=reps)
            label = ", ".join(f"{f.split('.')[-1]}={v}" for f, v in zip(factors, g, strict=True))
            (line,) = ax.plot(steps, mean, label=f"{label} (n={len(curves)})")
            ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set_xlabel("frames" if command == "train-ppo" else "epoch")
        ax.set_ylabel(key)
        ax.set_title(f"{key}: mean over seeds, {int(ci * 100)}% bootstrap CI", fontsize=9)
        ax.legend(fontsize=6)
        fig.tight_layout()
        name = f"{stem}_curve_{sanitize(key)}.png"
        fig.savefig(out_dir / name, dpi=100)
        plt.close(fig)
        written.append(name)
    return written


def _iter_studies(run_dir: Path) -> Iterator[tuple[str, DictConfig, DictConfig, DictConfig]]:
    """(name, study, ablation, ablate options) of the ablate run stored in `run_dir`."""
    stored = OmegaConf.load(run_dir / ".hydra" / "config.yaml")
    ab = stored.ablation
    opts = stored.get("ablate") or OmegaConf.create({})
    for name, study in _studies(ab):
        yield name, study, ab, opts


def _grid_spec(path: Path) -> dict[str, Any]:
    """What must match for two ablate dirs to pool: the preset (by its current name) and every
    setting of it that changes what runs (not `seeds`, nor the analysis: `compare`, `ttest`,
    `metrics` and `paper`, which the first dir's preset gives), and the overrides each run gets."""
    stored = OmegaConf.load(path / ".hydra" / "config.yaml")
    spec = {key: _plain(stored.get(key)) for key in ("ablation", "overrides")}
    for key in ("seeds", *_ANALYSIS_KEYS):
        spec["ablation"].pop(key, None)
    spec["ablation"]["name"] = _preset_name(spec["ablation"].get("name"))
    return spec


def _grids_apart(ablation: dict[str, Any]) -> tuple[dict[str, Any], dict[str, dict[str, list]]]:
    """A stored ablation without its grids, and the grids by study (`main`, then `studies.*`)."""
    rest = copy.deepcopy(ablation)
    grids = {"main": dict(rest.pop("grid", None) or {})}
    for name, study in (rest.get("studies") or {}).items():
        if isinstance(study, dict):
            grids[str(name)] = dict(study.pop("grid", None) or {})
    return rest, grids


def check_pool(root: Path, pool: Sequence[Path], field: str = "pool") -> None:
    """Ablate dirs pooled into `root`'s tables are the same preset run again: the same factors,
    base and per-run overrides (all but `ablation.seeds`, the top-level `seed`, which numbers
    the seeds from, and the analysis keys, which root's preset gives: `_grid_spec`). A pooled dir may run a subset of `root`'s cells (each
    factor's values a subset of root's: more seeds for the cells a claim rests on), never a
    cell `root`'s grid lacks; and no study, cell and seed is finished in two of the dirs."""
    if not is_ablate_dir(root):
        raise ConfigError(f"{field}: dir={root} is not an ablate dir; only ablations pool")
    ours = _grid_spec(root)
    ours_rest, ours_grids = _grids_apart(ours["ablation"])
    for d in pool:
        if not is_ablate_dir(d):
            raise ConfigError(f"{field}: {d} is not an ablate dir (no ablate .hydra/config.yaml)")
        theirs = _grid_spec(d)
        theirs_rest, theirs_grids = _grids_apart(theirs["ablation"])
        for key, a, b in (
            ("ablation", theirs_rest, ours_rest),
            ("overrides", theirs["overrides"], ours["overrides"]),
        ):
            if a != b:
                raise ConfigError(
                    f"{field}: {d} ran another grid than dir={root}: its {key} "
                    f"({_short(a)}) differ ({_short(b)}); only ablation.seeds, seed and a "
                    "subset of the grid's values may differ"
                )
        for study, grid in theirs_grids.items():
            mine = ours_grids.get(study, {})
            where = "" if study == "main" else f"study {study}: "
            if set(grid) != set(mine):
                raise ConfigError(
                    f"{field}: {d} ran another grid than dir={root}: {where}its factors "
                    f"({', '.join(map(str, grid))}) differ ({', '.join(map(str, mine))})"
                )
            for factor, values in grid.items():
                held = [_fmt(v) for v in mine[factor]]
                for v in values:
                    if _fmt(v) not in held:
                        raise ConfigError(
                            f"{field}: {d} ran {where}{factor}={_fmt(v)}, a value dir={root}'s "
                            f"grid lacks ({', '.join(held)}); a pooled dir may run a subset of "
                            "dir's cells: give the dir with the fuller grid as dir="
                        )
    seen: dict[tuple, Path] = {}
    for d in [root, *pool]:
        for name, study, _, _ in _iter_studies(d):
            for row in load_rows(d, name, study)[0]:
                cell = tuple(sorted((str(f), _fmt(row[str(f)])) for f in study.grid))
                key = (name, cell, row["seed"])
                if key in seen:
                    raise ConfigError(
                        f"{field}: {seen[key]} and {d} both ran study {name} "
                        f"{', '.join(f'{f}={v}' for f, v in cell)} "
                        f"seed {row['seed']}; pooled ablations "
                        "need disjoint seeds (start the next one at seed=<the first unused>)"
                    )
                seen[key] = d


def is_ablate_dir(path: Path) -> bool:
    record = path / ".hydra" / "config.yaml"
    if not record.is_file():
        return False
    try:
        return OmegaConf.load(record).get("task_name") == "ablate"
    except Exception:
        return False


def with_compare(study: DictConfig, compare: Any) -> DictConfig:
    """`study` with its comparisons replaced by `compare` (a list; its old `ttest:` dropped)."""
    study = study.copy()
    with open_dict(study):
        study.compare = OmegaConf.create(_plain(compare))
        study.pop("ttest", None)
    return study


def summarise_dir(
    run_dir: Path,
    out_dir: Path,
    echo: bool = False,
    pool: Sequence[Path] = (),
    compare: Any = None,
) -> list[tuple[str, dict[str, Any]]]:
    """Every study of an ablate dir with finished runs, its tables and figures in out_dir;
    with `pool` (ablate dirs of the same grid at other seeds, `check_pool`) over all their runs;
    with `compare` (a list) the main study's comparisons are those instead of its preset's."""
    out = []
    for name, study, ab, opts in _iter_studies(run_dir):
        if compare is not None and name == "main":
            study = ab = with_compare(study, compare)
        result = summarise_study(name, study, ab, opts, [run_dir, *pool], out_dir, echo=echo)
        if result["runs"]:
            out.append((name, result))
    return out


__all__: list[str] = [
    "aggregate",
    "cell_overrides",
    "cells",
    "check_pool",
    "comparisons",
    "is_ablate_dir",
    "load_rows",
    "measure_ppo_rate",
    "plot",
    "plot_curves",
    "pooled_rows",
    "resume_args",
    "run",
    "run_job",
    "significance",
    "summarise_dir",
    "summarise_study",
    "validate",
    "validate_compare",
    "with_compare",
    "write_tables",
]
