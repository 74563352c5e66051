"""Where an ablation's runs execute: here (`ablate.launcher=local`, spawned processes), or
through submitit on a Slurm cluster (`slurm`) or its local executor (`submitit_local`).

`gazebench sweep ... hydra/launcher=submitit_slurm|submitit_local|joblib` uses Hydra's own
launcher plugins for the same thing; `check_hydra_launcher` refuses, in one line, a launcher
whose plugin is not installed or a Slurm one without `sbatch` on PATH.

Each run is one submitit job: the picklable spec `ablate._prepare` builds, run by
`ablate.run_job` in the job's process. At most `ablate.jobs` are queued or running at a time
(on Slurm, raise it to let the scheduler run the whole grid at once). A job that fails is
reported with its submitit log path, and the others go on; `ablate resume=<dir>` reruns only
the failed or missing runs.
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gazebench.runtime.errors import ConfigError

log = logging.getLogger(__name__)
LAUNCHERS = ("local", "slurm", "submitit_local")
# Hydra launcher plugins a sweep may name, and the module each needs.
HYDRA_LAUNCHERS = {
    "submitit_slurm": "hydra_plugins.hydra_submitit_launcher",
    "submitit_local": "hydra_plugins.hydra_submitit_launcher",
    "joblib": "hydra_plugins.hydra_joblib_launcher",
}
_POLL_S = 2.0


def _need(module: str, what: str) -> None:
    import importlib.util

    try:
        found = importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        found = False
    if not found:
        raise ConfigError(f"{what} needs {module.split('.')[-1]}: pip install 'gazebench[slurm]'")


def _need_sbatch(what: str) -> None:
    if shutil.which("sbatch") is None:
        raise ConfigError(
            f"{what}: no sbatch on PATH; run it where Slurm's commands are (a login node), or "
            "use a local launcher"
        )


def check_hydra_launcher(overrides: list[str]) -> None:
    """A sweep's `hydra/launcher=<name>`: its plugin is installed, and Slurm's is usable here."""
    for o in overrides:
        key, _, value = o.lstrip("+~").partition("=")
        if key != "hydra/launcher" or value in ("basic", ""):
            continue
        if value not in HYDRA_LAUNCHERS:
            raise ConfigError(
                f"hydra/launcher={value}: choose one of basic, {', '.join(HYDRA_LAUNCHERS)}"
            )
        _need(HYDRA_LAUNCHERS[value], f"hydra/launcher={value}")
        if value == "submitit_slurm":
            _need_sbatch(f"hydra/launcher={value}")


def validate_launcher(cfg: DictConfig) -> None:
    launcher = OmegaConf.select(cfg, "ablate.launcher")
    if launcher not in LAUNCHERS:
        raise ConfigError(f"ablate.launcher={launcher!r}: must be one of {', '.join(LAUNCHERS)}")
    if launcher == "local":
        return
    _need("submitit", f"ablate.launcher={launcher}")
    if launcher == "slurm":
        _need_sbatch(f"ablate.launcher={launcher}")
    timeout = OmegaConf.select(cfg, "ablate.slurm.timeout_min")
    if isinstance(timeout, bool) or not isinstance(timeout, int) or timeout < 1:
        raise ConfigError(f"ablate.slurm.timeout_min={timeout!r}: must be an integer >= 1")


def make_executor(cfg: DictConfig, run_dir: Path, threads: int) -> Any:
    """The submitit executor of `ablate.launcher` (slurm | submitit_local): its logs go to
    `<ablate dir>/.submitit/`, each job gets `threads` CPUs."""
    import submitit

    opts = cfg.ablate
    cluster = "slurm" if opts.launcher == "slurm" else "local"
    executor = submitit.AutoExecutor(folder=str(run_dir / ".submitit"), cluster=cluster)
    slurm = opts.slurm
    params: dict[str, Any] = {
        "timeout_min": int(slurm.timeout_min),
        "cpus_per_task": int(threads),
        "name": f"gazebench-{cfg.ablation.name}",
    }
    if cluster == "slurm":
        if slurm.get("partition"):
            params["slurm_partition"] = str(slurm.partition)
        if slurm.get("mem_gb"):
            params["mem_gb"] = float(slurm.mem_gb)
        extra = slurm.get("additional")
        extra = OmegaConf.to_container(extra, resolve=True) if extra else {}
        if extra:
            params["slurm_additional_parameters"] = extra
    executor.update_parameters(**params)
    return executor


def run_on_executor(
    executor: Any,
    jobs: list[Any],
    prepare: Callable[[Any], dict[str, Any]],
    run_job: Callable[[dict[str, Any]], float],
    width: int,
    finished: Callable[[int, float], None],
) -> list[tuple[int, str]]:
    """Submit the jobs `width` at a time; returns (run, error with its log path) of failures."""
    queue = list(jobs)
    running: dict[Any, Any] = {}  # submitit job -> ablate job
    failures: list[tuple[int, str]] = []

    def submit_next() -> None:
        job = queue.pop(0)
        sub = executor.submit(run_job, prepare(job))
        log.info("ablate: run %d is %s job %s", job.index, executor.cluster, sub.job_id)
        running[sub] = job

    try:
        while queue and len(running) < width:
            submit_next()
        while running:
            done = [s for s in running if s.done()]
            if not done:
                time.sleep(_POLL_S)
                continue
            for sub in done:
                job = running.pop(sub)
                try:
                    finished(job.index, float(sub.result()))
                except Exception as e:  # one failed run must not lose the others
                    line = " ".join(str(e).split())[-300:]
                    msg = f"{type(e).__name__}: {line} (log: {sub.paths.stderr})"
                    log.error("ablate: run %d failed: %s", job.index, msg)
                    failures.append((job.index, msg))
                if queue:
                    submit_next()
    except BaseException:
        for sub in running:  # Ctrl-C: the queued and running jobs go too
            sub.cancel(check=False)
        raise
    return sorted(failures)


__all__ = [
    "HYDRA_LAUNCHERS",
    "LAUNCHERS",
    "check_hydra_launcher",
    "make_executor",
    "run_on_executor",
    "validate_launcher",
]
