"""`gazebench ablate ablation=<preset>`: a named grid of train runs with seeds, then a table.

A preset (conf/ablation/*.yaml) names the command, base overrides, the factors and their
values, the number of seeds and the metrics. Cells run one after another in this process,
each in `<run dir>/<k>/` with its full config in `.hydra/`, like a Hydra multirun job. The
aggregate goes to `ablation.csv`, `ablation.md` (mean ± std over seeds) and `ablation.png`.
"""

from __future__ import annotations

import csv
import itertools
import logging
import math
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict

from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import write_summary

log = logging.getLogger(__name__)
KINDS = ("grid", "ofat")
# command -> (config name, task module)
COMMANDS = {
    "train-ppo": ("train_ppo", "gazebench.tasks.train_ppo"),
    "train-gaze": ("train_gaze", "gazebench.tasks.train_gaze"),
    "train-tagil": ("train_tagil", "gazebench.tasks.train_tagil"),
}
# Keys of the ablate config itself; the CLI passes every other override to the cells.
OWN_KEYS = ("ablation", "seed", "name", "overrides", "hydra", "paths", "debug", "task_name")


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
    return [*ablation.base, *extra, *(f"{k}={_fmt(v)}" for k, v in cell.items()), f"seed={seed}"]


def _studies(ab: DictConfig) -> list[tuple[str, DictConfig]]:
    """The preset's extra studies (run first, e.g. TAGIL's Table 1), then its main grid."""
    out = []
    for name, study in (ab.get("studies") or {}).items():
        merged = OmegaConf.merge(
            {"kind": "grid", "seeds": ab.seeds, "eval_episodes": 0, "base": []}, study
        )
        out.append((str(name), merged))
    return [*out, ("main", ab)]


def _validate_study(name: str, ab: DictConfig, cfg: DictConfig, compose) -> None:
    field = "ablation" if name == "main" else f"ablation.studies.{name}"
    if ab.command not in COMMANDS:
        raise ConfigError(f"{field}.command={ab.command!r}: must be one of {', '.join(COMMANDS)}")
    if ab.kind not in KINDS:
        raise ConfigError(f"{field}.kind={ab.kind!r}: must be one of {', '.join(KINDS)}")
    for key in ("seeds", "eval_episodes"):
        v = ab.get(key)
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "seeds" else 0):
            raise ConfigError(
                f"{field}.{key}={v!r}: must be an integer >= {1 if key == 'seeds' else 0}"
            )
    if not ab.grid:
        raise ConfigError(f"{field}.grid: needs at least one factor with a list of values")
    for key, values in ab.grid.items():
        if not OmegaConf.is_list(values) or len(values) == 0:
            raise ConfigError(f"{field}.grid.{key}: must be a non-empty list of values")
    config_name, module_name = COMMANDS[ab.command]
    module = __import__(module_name, fromlist=["validate"])
    depends = ab.get("checkpoint_from") is not None
    for cell in cells(ab):
        for seed in range(int(ab.seeds)):
            sub = compose(
                config_name, cell_overrides(ab, list(cfg.overrides), cell, int(cfg.seed) + seed)
            )
            if not depends:  # a checkpoint another study has yet to write cannot be checked now
                module.validate(sub)


def validate(cfg: DictConfig) -> None:
    ab = cfg.ablation
    with _composer() as compose:
        for name, study in _studies(ab):
            _validate_study(name, study, cfg, compose)


@contextmanager
def _composer():
    """compose() inside a running Hydra app, or with its own config dir in tests."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from gazebench.cli import CONF_DIR
    from gazebench.runtime.hydra_entry import compose_error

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


def run(cfg: DictConfig) -> dict[str, Any]:
    ab = cfg.ablation
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    done: dict[str, list[dict[str, Any]]] = {}
    job = 0
    summary: dict[str, Any] = {}
    with _composer() as compose:
        for name, study in _studies(ab):
            rows, job = _run_study(name, study, cfg, compose, run_dir, job, done)
            done[name] = rows
            factors = [str(k) for k in study.grid]
            metrics = list(study.metrics)
            table = aggregate(rows, factors, metrics)
            tests = significance(rows, factors, study.ttest) if study.get("ttest") else []
            stem = "ablation" if name == "main" else f"ablation_{name}"
            split = (
                "eval" if int(study.eval_episodes) > 0 or study.command != "train-ppo" else "train"
            )
            title = f"{ab.name}{'' if name == 'main' else ' / ' + name} ({study.command}, {split}, {study.seeds} seeds)"
            write_tables(
                run_dir, rows, table, factors, metrics, title=title, tests=tests, stem=stem
            )
            plot(run_dir / f"{stem}.png", table, factors, metrics)
            summary[name] = {"table": table, "tests": tests, "runs": len(rows)}
    main = summary["main"]
    result = {
        "ablation": str(ab.name),
        "cells": len(cells(ab)),
        "runs": job,
        "table": main["table"],
        "studies": summary,
    }
    write_summary(cfg, {"cells": len(cells(ab)), "runs": job}, studies=summary)
    return result


def _source_run(study: DictConfig, done: dict[str, list[dict]], seed: int) -> str:
    """The run dir of `checkpoint_from.study`'s cell matching `checkpoint_from.cell`, same seed."""
    src = study.checkpoint_from
    want = {str(k): _fmt(v) for k, v in src.cell.items()}
    rows = [r for r in done[str(src.study)] if all(_fmt(r.get(k)) == v for k, v in want.items())]
    same_seed = [r for r in rows if r["seed"] == seed] or rows
    if not same_seed:
        raise ConfigError(
            f"ablation checkpoint_from: no run of study {src.study!r} matches {dict(want)}"
        )
    return str(same_seed[0]["run_dir"])


def _run_study(
    name: str, study: DictConfig, cfg: DictConfig, compose, run_dir: Path, job: int, done: dict
) -> tuple[list[dict[str, Any]], int]:
    import importlib

    from gazebench.tasks import evaluate

    config_name, module_name = COMMANDS[study.command]
    task = importlib.import_module(module_name)
    split = "eval" if int(study.eval_episodes) > 0 or study.command != "train-ppo" else "train"
    all_cells = cells(study)
    rows: list[dict[str, Any]] = []
    for cell in all_cells:
        for s in range(int(study.seeds)):
            seed = int(cfg.seed) + s
            overrides = cell_overrides(study, list(cfg.overrides), cell, seed)
            if study.get("checkpoint_from") is not None:
                overrides.append(f"{study.checkpoint_from.key}={_source_run(study, done, seed)}")
            job_dir = run_dir / str(job)
            sub = compose(config_name, overrides)
            with open_dict(sub):
                sub.paths.output_dir = str(job_dir)
                sub.paths.runs_dir = (
                    cfg.paths.runs_dir
                )  # caches and `auto` look-ups as the ablation's
            _record(job_dir, sub, overrides)
            log.info("ablate %s/%s: job %d, seed %d: %s", cfg.ablation.name, name, job, seed, cell)
            metrics = task.run(sub)
            if int(study.eval_episodes) > 0 and study.command == "train-ppo":
                ev = compose(
                    "eval",
                    [
                        f"checkpoint={job_dir}",
                        f"episodes={int(study.eval_episodes)}",
                        f"seed={seed}",
                    ],
                )
                with open_dict(ev):
                    ev.paths.output_dir = str(job_dir / "eval")
                metrics = evaluate.run(ev)
            rows.append(
                {
                    "job": job,
                    "seed": seed,
                    **cell,
                    **{k: _metric(metrics, v, split) for k, v in study.metrics.items()},
                    "run_dir": str(job_dir),
                }
            )
            job += 1
    return rows, job


def _metric(metrics: dict, key: str, split: str) -> float:
    """A preset names `eval/...` keys; with no held-out eval of PPO cells, the train window."""
    if split == "train" and key.startswith("eval/") and key not in metrics:
        key = "train/" + key[len("eval/") :]
    return float(metrics.get(key, math.nan))


def _record(job_dir: Path, cfg: DictConfig, overrides: list[str]) -> None:
    hydra_dir = job_dir / ".hydra"
    hydra_dir.mkdir(parents=True, exist_ok=True)
    OmegaConf.save(cfg, hydra_dir / "config.yaml")
    OmegaConf.save(OmegaConf.create(overrides), hydra_dir / "overrides.yaml")


def aggregate(rows: list[dict], factors: list[str], metrics: list[str]) -> list[dict[str, Any]]:
    """One row per cell: each metric's mean and sample std over seeds (NaN std for one seed)."""
    from gazebench.algos.stats import mean_std_table

    finite = [{**r, **{m: r[m] if np.isfinite(r[m]) else None for m in metrics}} for r in rows]
    table: list[dict[str, Any]] = []
    for m in metrics:
        for k, entry in enumerate(mean_std_table(finite, factors, m)):
            if len(table) <= k:
                table.append({**{f: entry[f] for f in factors}, "n": entry["n"]})
            table[k][f"{m}_mean"], table[k][f"{m}_std"] = entry["mean"], entry["std"]
    return table


def significance(rows: list[dict], factors: list[str], ttest: DictConfig) -> list[dict[str, Any]]:
    """Welch's t-test of `ttest.a` vs `ttest.b` on factor `ttest.factor`, per setting of the
    other factors (e.g. per game, as TAGIL's Table 2)."""
    from gazebench.algos.stats import welch_ttest

    others = [f for f in factors if f != ttest.factor]
    out = []
    for key in dict.fromkeys(tuple(r[f] for f in others) for r in rows):
        sel = [r for r in rows if tuple(r[f] for f in others) == key]
        a = [r[ttest.metric] for r in sel if _fmt(r[ttest.factor]) == _fmt(ttest.a)]
        b = [r[ttest.metric] for r in sel if _fmt(r[ttest.factor]) == _fmt(ttest.b)]
        t, p = welch_ttest(a, b) if len(a) > 1 and len(b) > 1 else (math.nan, math.nan)
        out.append(
            {**dict(zip(others, key, strict=True)), "t": t, "p": p, "n_a": len(a), "n_b": len(b)}
        )
    return out


def write_tables(
    run_dir: Path,
    rows: list[dict],
    table: list[dict],
    factors: list[str],
    metrics: list[str],
    title: str,
    tests: list[dict] | None = None,
    stem: str = "ablation",
) -> None:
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
    header = [*factors, *metrics, "n"]
    lines = [f"# {title}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for t in table:
        cells_ = [_fmt(t[f]) for f in factors] + [_pm(t, m) for m in metrics] + [str(t["n"])]
        lines.append("| " + " | ".join(cells_) + " |")
    for test in tests:
        others = [k for k in test if k not in ("t", "p", "n_a", "n_b")]
        where = ", ".join(f"{k}={_fmt(test[k])}" for k in others) or "all runs"
        lines.append(
            f"\nWelch t-test, {where}: t = {test['t']:.3f}, p = {test['p']:.4f} (n = {test['n_a']}, {test['n_b']})"
        )
    (run_dir / f"{stem}.md").write_text("\n".join(lines) + "\n")

    from rich.console import Console
    from rich.table import Table

    rt = Table(title=title)
    for h in header:
        rt.add_column(h, justify="right" if h in metrics or h == "n" else "left")
    for t in table:
        rt.add_row(*([_fmt(t[f]) for f in factors] + [_pm(t, m) for m in metrics] + [str(t["n"])]))
    Console(width=max(100, 16 * len(header))).print(rt)
    for line in lines:
        if line.startswith("\nWelch"):
            print(line.strip())


def _pm(t: dict, m: str) -> str:
    mean, std = t[f"{m}_mean"], t[f"{m}_std"]
    return f"{mean:.3f} ± {std:.3f}" if np.isfinite(std) else f"{mean:.3f}"


def plot(path: Path, table: list[dict], factors: list[str], metrics: list[str]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [", ".join(f"{f.split('.')[-1]}={_fmt(t[f])}" for f in factors) for t in table]
    fig, axes = plt.subplots(
        1, len(metrics), figsize=(4 * len(metrics), 0.4 * len(labels) + 1.5), squeeze=False
    )
    for ax, m in zip(axes[0], metrics, strict=True):
        means = [t[f"{m}_mean"] for t in table]
        stds = [t[f"{m}_std"] for t in table]
        ax.barh(range(len(labels)), means, xerr=stds, color="tab:blue", alpha=0.8)
        ax.set_yticks(
            range(len(labels)), labels if ax is axes[0][0] else [""] * len(labels), fontsize=8
        )
        ax.set_title(m)
        ax.invert_yaxis()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
