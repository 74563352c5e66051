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
    "debug": {"null": "none"},  # the per-command profiles pick conf/debug/<config>/${debug}
}

# Config keys renamed when the three trainers got one `train:` block (device, threads,
# checkpoints kept, logging); their own knobs stay under gaze_train / bc / algo.
RENAMED_KEYS = {
    f"{trainer}.{key}": f"train.{key}"
    for trainer, keys in {
        "gaze_train": ("threads", "device", "tensorboard", "keep_checkpoints"),
        "bc": ("threads", "tensorboard", "keep_checkpoints"),
    }.items()
    for key in keys
}


# Config groups renamed ({old: new}): `old=<option>` and `old.<key>=...` still run.
RENAMED_GROUPS = {"model": "gaze_model"}  # train-gaze's gaze networks (conf/gaze_model/)

# Groups renamed for one command only ({command: {old: new}}): `policy` stays the PPO heads
# (train-ppo, bench) and the policy eval plays, but train-tagil's imitation nets (bc, agil,
# tagil) are conf/imitation/.
RENAMED_GROUPS_OF = {"train-tagil": {"policy": "imitation"}}


def renamed_override(arg: str, command: str | None = None) -> tuple[str, str | None]:
    """`arg` (a `key=value` override of `command`, where given) in today's spelling, and a
    deprecation note where it used an old option or key name (None where it did not)."""
    key, sep, value = arg.partition("=")
    if not sep:
        return arg, None
    prefix, bare = key[: len(key) - len(key.lstrip("+~"))], key.lstrip("+~")
    if bare in RENAMED_KEYS:
        new = f"{prefix}{RENAMED_KEYS[bare]}={value}"
        return new, f"{arg} is deprecated; it is now {new}"
    group, dot, rest = bare.partition(".")
    groups = {**RENAMED_GROUPS, **RENAMED_GROUPS_OF.get(command or "", {})}
    if group in groups:
        new = f"{prefix}{groups[group]}{dot}{rest}={value}"
        return new, f"{arg} is deprecated; it is now {new}"
    renames = RENAMED_OPTIONS.get(bare)
    if renames and any(v in renames for v in value.split(",")):
        new = f"{key}={','.join(renames.get(v, v) for v in value.split(','))}"
        return new, f"{arg} is deprecated; it is now {new}"
    return arg, None


__all__ = [
    "RENAMED_GROUPS",
    "RENAMED_GROUPS_OF",
    "RENAMED_KEYS",
    "RENAMED_OPTIONS",
    "TASKS",
    "Task",
    "renamed_override",
]
