"""The `gazebench` command: pops the subcommand and hands the rest of argv to @hydra.main.

Dispatching through @hydra.main (not the compose API) keeps multirun, launchers, `--cfg`,
`--help` and tab completion, which the compose API alone does not give.
"""

from __future__ import annotations

import importlib
import os
import sys

import gazebench  # noqa: F401  (sets MUJOCO_GL before anything imports mujoco)
from gazebench.runtime.errors import GazebenchError, one_line
from gazebench.runtime.paths import CONF_DIR  # re-exported: `gazebench.cli.CONF_DIR` still works
from gazebench.tasks.registry import (  # noqa: F401  (`cli.TASKS`, `cli.Task` as before)
    RENAMED_OPTIONS,
    TASKS,
    Task,
    renamed_override,
)

ALIASES = {
    ("train", "ppo"): "train-ppo",
    ("train", "gaze"): "train-gaze",
    ("train", "tagil"): "train-tagil",
}


def _renamed(args: list[str], command: str) -> list[str]:
    out = []
    for arg in args:
        if arg.startswith("backbone=timm:"):  # any timm model: backbone=timm:<name>
            out += ["backbone=timm", f"backbone.name={arg.split(':', 1)[1]}"]
            continue
        arg, note = renamed_override(arg, command)
        if note:
            print(f"gazebench: note: {note}", file=sys.stderr)
        out.append(arg)
    return out


# Hydra flags that print something instead of running; no pre-validation for them.
_INFO_FLAGS = {
    "-h",
    "--help",
    "--hydra-help",
    "--version",
    "-c",
    "--cfg",
    "-i",
    "--info",
    "-sc",
    "--shell-completion",
}
_FLAGS_WITH_VALUE = {
    "-c",
    "--cfg",
    "-p",
    "--package",
    "-cp",
    "--config-path",
    "-cn",
    "--config-name",
    "-cd",
    "--config-dir",
    "-sc",
    "--shell-completion",
    "--experimental-rerun",
}


def usage() -> str:
    width = max(len(n) for n in TASKS)
    lines = [
        "usage: gazebench <command> [hydra overrides] [-m] [--cfg job] [--help]",
        "",
        "commands:",
    ]
    for name, task in TASKS.items():
        lines.append(f"  {name:<{width}}  {task.description}")
    lines += [
        "",
        "aliases: `train ppo` = train-ppo, `train gaze` = train-gaze, `train tagil` = train-tagil",
        "`gazebench <command> --help` shows that command's config groups and options.",
    ]
    return "\n".join(lines)


def _fail(message: str) -> int:
    print(f"gazebench: error: {one_line(message)}", file=sys.stderr)
    return 2


def _split_command(argv: list[str]) -> tuple[str | None, list[str]]:
    if len(argv) >= 2 and (argv[0], argv[1]) in ALIASES:
        return ALIASES[(argv[0], argv[1])], argv[2:]
    if not argv:
        return None, []
    return argv[0], argv[1:]


def _overrides_and_flags(args: list[str]) -> tuple[list[str], list[str]]:
    overrides, flags, i = [], [], 0
    while i < len(args):
        a = args[i]
        if a.startswith("-"):
            flags.append(a)
            if a in _FLAGS_WITH_VALUE and i + 1 < len(args):
                flags.append(args[i + 1])
                i += 1
        else:
            overrides.append(a)
        i += 1
    return overrides, flags


def _complete(argv: list[str]) -> int | None:
    """Route Hydra's bash completion (`gazebench -sc query=bash`) to the command being typed."""
    line = os.environ.get("COMP_LINE")
    if not (argv[:1] in (["-sc"], ["--shell-completion"]) and line and "query" in " ".join(argv)):
        return None
    words = line.split()
    if len(words) <= 1 or (len(words) == 2 and not line.endswith(" ")):
        prefix = words[1] if len(words) == 2 else ""
        print(" ".join(n for n in TASKS if n.startswith(prefix)))
        return 0
    command, rest = _split_command(words[1:])
    if command not in TASKS:
        return 0
    os.environ["COMP_LINE"] = " ".join([words[0], *rest]) + (" " if line.endswith(" ") else "")
    return _run_hydra(command, argv)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    completed = _complete(argv)
    if completed is not None:
        return completed
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(usage())
        return 0
    command, rest = _split_command(argv)
    if command not in TASKS:
        kinds = [k for (word, k) in ALIASES if word == command]
        if kinds:  # `gazebench train` alone, or `train foo`: the word of a two-word alias
            return _fail(
                f"{command} needs one of {', '.join(kinds)}: {command} {'|'.join(kinds)} (the "
                f"commands {', '.join(ALIASES[(command, k)] for k in kinds)})"
            )
        return _fail(f"unknown command {command!r}; valid commands: {', '.join(TASKS)}")
    task = TASKS[command]
    if command == "sweep":
        swept = _sweep_args(rest)
        if isinstance(swept, int):
            return swept
        command, rest = swept
    elif task.positional and rest and "=" not in rest[0] and not rest[0].startswith("-"):
        rest = [f"{task.positional}={rest[0]}", *rest[1:]]
    elif command == "ablate":
        rest = _ablate_args(rest)
    return _run_hydra(command, rest)


def _ablate_args(rest: list[str]) -> list[str]:
    """Overrides the ablate config does not own go to every cell (`overrides=[...]`);
    `resume=<dir>` brings back that run's overrides and writes into that dir."""
    from gazebench.tasks.ablate import OWN_KEYS, resume_args

    own, cell = [], []
    for a in rest:
        if a.startswith("launcher="):  # the short form of ablate.launcher=
            a = f"ablate.{a}"
        key = (
            a.split("=", 1)[0].lstrip("+~").split(".")[0]
            if "=" in a and not a.startswith("-")
            else None
        )
        if key is None or key in OWN_KEYS:
            own.append(a)
        else:
            cell.append(a)
        if key == "debug":
            cell.append(a)
    if not cell:
        return resume_args(own)
    quoted = ",".join("'" + c.replace("'", "\\'") + "'" for c in cell)
    return resume_args([*own, f"overrides=[{quoted}]"])


def _sweep_args(rest: list[str]) -> tuple[str, list[str]] | int:
    """`gazebench sweep [train-ppo|train-gaze|...] a=1,2 b=x,y` is a multirun of that config."""
    target = "train-ppo"
    if rest and rest[0] in TASKS:
        target, rest = rest[0], rest[1:]
    if not TASKS[target].config_name.startswith("train"):
        trainable = [n for n in TASKS if n.startswith("train")]
        return _fail(
            f"sweep target {target!r} is not a trainable command; choose one of {', '.join(trainable)}"
        )
    return target, ["--multirun", *[a for a in rest if a not in ("-m", "--multirun")]]


def _open_env_override(arg: str) -> str:
    """eval's `env:` starts empty (it overrides the checkpoint's env, or env_defaults), so Hydra
    would refuse `env.complexity=complex` as a new key: it is set with `++` (add or override)."""
    return f"++{arg}" if arg.startswith("env.") and "=" in arg else arg


def _run_hydra(command: str, args: list[str]) -> int:
    task = TASKS[command]
    if not CONF_DIR.is_dir():
        return _fail(f"config dir {CONF_DIR} not found; set GAZEBENCH_CONF_DIR to the repo's conf/")
    args = _renamed(args, command)
    if task.config_name == "eval":
        args = [_open_env_override(a) for a in args]
    overrides, flags = _overrides_and_flags(args)
    from gazebench.runtime.hydra_entry import hydra_main, precheck

    module = importlib.import_module(task.module)
    if not set(flags) & _INFO_FLAGS:
        try:
            multirun = "-m" in flags or "--multirun" in flags
            from gazebench.tasks.launchers import check_hydra_launcher

            check_hydra_launcher(overrides)
            precheck(
                CONF_DIR,
                task.config_name,
                overrides,
                multirun,
                getattr(module, "validate", None),
                getattr(module, "GROUP_CHOICES", None),
            )
        except GazebenchError as e:
            return _fail(str(e))
    sys.argv = [f"gazebench-{command}", *args]
    return hydra_main(CONF_DIR, task.config_name, module.run, getattr(module, "validate", None))


if __name__ == "__main__":
    sys.exit(main())
