"""The subcommand table: command -> (config name, task module). The one plain dict of the CLI.

It lives in the tasks layer so that `gazebench.cli` (which dispatches on it) and tasks that
run other commands (`ablate`) read the same table without importing each other. Modules
are named, not imported: nothing heavy loads until a command runs.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Task:
    config_name: str
    # defines run(cfg) -> dict, validate(cfg) and optionally GROUP_CHOICES
    module: str
    description: str
    positional: str | None = (
        None  # `gazebench data preview-env` == `gazebench data action=preview-env`
    )


TASKS: dict[str, Task] = {
    "train-gaze": Task(
        "train_gaze",
        "gazebench.tasks.train_gaze",
        "train a gaze model (image heatmap, AGIL or T-Gaze)",
    ),
    "train-ppo": Task(
        "train_ppo", "gazebench.tasks.train_ppo", "PPO on a visual env (KitchenSearch)"
    ),
    "train-tagil": Task(
        "train_tagil",
        "gazebench.tasks.train_tagil",
        "behavioural cloning from demonstrations (BC, AGIL, TAGIL)",
    ),
    "eval": Task("eval", "gazebench.tasks.evaluate", "evaluate a checkpoint on held-out layouts"),
    "ablate": Task(
        "ablate", "gazebench.tasks.ablate", "a named ablation preset with seeds, a table and plots"
    ),
    "sweep": Task(
        "train_ppo", "gazebench.tasks.train_ppo", "a Hydra multirun grid over a train config"
    ),
    "data": Task(
        "data", "gazebench.tasks.data", "write synthetic datasets, preview envs", "action"
    ),
    "report": Task(
        "report", "gazebench.tasks.report", "tables and figures from finished runs", "dir"
    ),
    "bench": Task("bench", "gazebench.bench", "side-by-side throughput figures", "suite"),
    "export": Task(
        "export", "gazebench.tasks.export", "a trained policy or gaze model as ONNX", "format"
    ),
}


# Config options renamed after what they are ({group: {old: new}}). The old spelling still
# runs: the CLI rewrites it and prints one deprecation line; conf/ keeps the old file as an
# alias of the new one, for configs that name it; `ablate resume=` takes a run dir made under
# the old name.
RENAMED_OPTIONS = {
    "reward": {"seed000": "gaze_search"},
    "ablation": {"seed000": "fusion"},
}

__all__ = ["RENAMED_OPTIONS", "TASKS", "Task"]
