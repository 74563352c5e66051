#!/usr/bin/env python3
"""`make results`: rerun every experiment behind docs/results/ and write its tables, plots and
JSON summaries there again.

Each step runs its commands into its own runs dir (`runs/results/<step>/`) and then copies the
files the commands wrote (ablation tables and plots, run summaries, bench output) into its
docs/results folder, with `make_results.json` beside them: the commit, the machine and the
wall time. The READMEs there are not rewritten: they hold the analysis, and say which commit
their numbers come from; compare them with the regenerated tables.

Resumable: a step whose ablation stopped is resumed (`ablate resume=<dir>`), a train-gaze run
that finished is kept, and a step that finished is skipped (`--force` reruns it).

    scripts/make_results.py                      # everything: about 15 h on 2 cores (--dry-run sums the steps)
    scripts/make_results.py --only gaze bench    # some steps
    scripts/make_results.py --dry-run            # the commands and each step's estimated time
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GAZEBENCH = [sys.executable, "-m", "gazebench.cli"]
TAGIL_GAZE_BASE = (
    "ablation.studies.gaze.base=['dataset=atari_head','difficulty.min_predicted_hard_ratio=0.25',"
    "'train.threads=1']"
)


def _tagil_base(*extra: str) -> str:
    return (
        "ablation.base=["
        + ",".join(f"'{o}'" for o in ("experiment=tagil_paper", "train.threads=1", *extra))
        + "]"
    )


@dataclass
class Command:
    """One gazebench command of a step. `kind`: gaze (a train-gaze run named `name`), ablate
    (an ablation named `name`, resumed where it stopped) or plain (run every time)."""

    args: list[str]
    kind: str = "plain"
    name: str = ""
    out: str = ""  # the docs/results sub-folder its files go to ("" = the step's folder)
    # an ablate that a preset's check may stop (the tagil difficulty-head guard): where it
    # does, `gazebench report` tabulates its finished runs, and those tables are the result
    may_stop: bool = False


@dataclass
class Step:
    folder: str  # under docs/results/
    hours: float  # measured on the 2-core Intel Xeon (docs/results READMEs)
    commands: list[Command] = field(default_factory=list)
    script: list[str] | None = None  # a script run instead of commands (it writes its own files)


# FastHeatmap's network before the seventeenth session (width 16, stride 4, no prior), which
# every committed FastHeatmap row and table below was made with.
OLD_FAST_NET = ("gaze_model.width=16", "gaze_model.decoder_stride=4", "gaze_model.prior=none")
# The fusion studies' gaze model: train-gaze's default before the sixteenth session (kl, 60
# epochs, 1,000 views of 100 kitchens), which their committed tables used.
FUSION_GAZE = (
    *OLD_FAST_NET,
    "loss=kl",
    "gaze_train.epochs=60",
    "gaze_train.lr_schedule=constant",
    "dataset.generate.n=1000",
    "dataset.generate.layouts=100",
)


def _gaze(name: str, *overrides: str) -> Command:
    return Command(["train-gaze", f"name={name}", "train.threads=1", *overrides], "gaze", name)


def _ablate(name: str, out: str, *overrides: str, may_stop: bool = False) -> Command:
    return Command(["ablate", f"name={name}", *overrides], "ablate", name, out, may_stop)


def _fusion_demo(suffix: str, reward: float, out: str = "", seeds: int = 3) -> Command:
    """fusion {none, weighted} x gaze reward {0, reward} at the demo's task and budget, `seeds`
    seeds, 50 held-out episodes a run, with the step's newest train-gaze model
    (`gaze.checkpoint=auto`)."""
    return _ablate(
        f"fusion_demo{suffix}",
        out,
        "ablation=fusion",
        "ablation.base=['gaze=learned','experiment=demo']",
        f"ablation.grid={{fusion: [none, weighted], reward.gaze_scale: [0.0, {reward}]}}",
        f"ablation.seeds={seeds}",
        "ablation.eval_episodes=50",
        "ablation.compare=[{factor: fusion, a: weighted, b: none},"
        f"{{factor: reward.gaze_scale, a: {reward}, b: 0.0}}]",
    )


FUSION_CONTRAST = "fusion: [none, weighted], reward.gaze_scale: [0.0, 0.05]"
POTENTIAL = (
    "ablation=fusion_complexity",
    "ablation.base=['gaze=learned','reward.gaze_shaping=potential']",
    "ablation.compare=[]",
)

STEPS: dict[str, Step] = {
    "gaze": Step(
        "gaze",
        1.2,
        [
            _gaze("default"),  # width 24, nll, 20 epochs, 64,000 views: about 45 min on one core
            _gaze("default_kl", *FUSION_GAZE),
            # the 8-kitchen rows of the page (318ab82, 1d47b96)
            _gaze(
                "old_default_mse",
                *OLD_FAST_NET,
                "loss=mse",
                "gaze_train.epochs=10",
                "gaze_train.lr_schedule=constant",
                "dataset.generate.n=200",
                "dataset.generate.layouts=8",
            ),
            _gaze(
                "kl_40_epochs",
                *OLD_FAST_NET,
                "loss=kl",
                "gaze_train.epochs=40",
                "gaze_train.lr_schedule=constant",
                "dataset.generate.n=1000",
                "dataset.generate.layouts=8",
            ),
            _gaze(
                "resnet_hflip",
                "gaze_model=resnet_heatmap",
                "loss=kl",
                "gaze_train.epochs=20",
                "gaze_train.lr_schedule=constant",
                "gaze_train.hflip=true",
                "dataset.generate.n=1000",
                "dataset.generate.layouts=8",
            ),
        ],
    ),
    "learning": Step(
        "learning/curve",
        1.5,
        script=["scripts/learning_results.py", "--seeds", "0", "1", "2", "--jobs", "2"],
    ),
    # the default (linear lr over the 1M) to 1M frames, seeds 0-2, scored every 50k: about
    # 1.7 h on a 2-core Zen 5 EPYC (twelfth session). The constant-lr curve beside it in
    # learning/curve_1m* is the earlier default's (`--only learning_1m algo.lr.kind=constant`).
    "learning_1m": Step(
        "learning/curve_1m_linear",
        1.7,
        script=[
            "scripts/learning_results.py",
            "--seeds",
            "0",
            "1",
            "2",
            "--frames",
            "1000000",
            "--eval-every",
            "50000",
            "--jobs",
            "2",
        ],
    ),
    # the demo's gaze model as it was (loss=kl; the demo now trains with the default nll)
    "fusion": Step(
        "fusion", 0.5, [_gaze("demo", "experiment=demo", "loss=kl"), _fusion_demo("", 0.5)]
    ),
    # the fusion grid again with the default train-gaze data (100 kitchens, 60 epochs) at 64 px,
    # at gaze reward 0.5 (3 seeds) and 0.05 (16 seeds); 0.45 h for the first ablate on a 2-core
    # AMD EPYC whose cores make test-slow shared. The committed r005 tables pool two ablate
    # dirs of the same commit (seeds 0-5, then seed=6 ablation.seeds=10: `report pool=`);
    # one ablate of 16 seeds runs the same 64 runs.
    "fusion_gaze100": Step(
        "fusion_gaze100",
        2.6,
        [
            _gaze("default64", "env.resolution=64", *FUSION_GAZE),
            _fusion_demo("_gaze100", 0.5),
            _fusion_demo("_gaze100_r005", 0.05, out="r005", seeds=16),
        ],
    ),
    # 99 runs of 100k frames: about 8.5 h on a 2-core Zen 5 EPYC with ablate.jobs=2. The claims
    # table pools the step's ablate dirs: scripts/fusion_claims.py runs/results/fusion_complexity/ablate/*
    "fusion_complexity": Step(
        "fusion_complexity",
        10.2,
        [
            _gaze("default", *FUSION_GAZE),
            # at the train-ppo defaults (the linear lr since e2798a1): linear_lr/. The tables
            # lower on the folder's page are the constant-lr record of df3b862 and 50556f3
            _ablate("fusion_complexity", "linear_lr", "ablation=fusion_complexity"),
            # seeds 3-5 of the cells the claims rest on (`report pool=` tables them with the
            # grid): every complex cell, and simple none/0, weighted/0 and weighted/0.05
            _ablate(
                "fusion_complexity_complex_s3",
                "linear_lr/complex_seeds3_5",
                "ablation=fusion_complexity",
                f"ablation.grid={{env.complexity: [complex], {FUSION_CONTRAST}}}",
                "seed=3",
            ),
            _ablate(
                "fusion_complexity_simple_s3_a",
                "linear_lr/simple_seeds3_5",
                "ablation=fusion_complexity",
                "ablation.grid={env.complexity: [simple], fusion: [none, weighted], "
                "reward.gaze_scale: [0.0]}",
                "seed=3",
            ),
            _ablate(
                "fusion_complexity_simple_s3_b",
                "linear_lr/simple_seeds3_5_reward",
                "ablation=fusion_complexity",
                "ablation.grid={env.complexity: [simple], fusion: [weighted], "
                "reward.gaze_scale: [0.05]}",
                "seed=3",
            ),
            # the potential-shaped gaze reward (reward.gaze_shaping=potential), seeds 0-2, 3-5
            _ablate(
                "fusion_complexity_potential",
                "linear_lr/potential",
                *POTENTIAL,
                "ablation.grid={env.complexity: [simple, complex], fusion: [weighted], "
                "reward.gaze_scale: [0.05]}",
            ),
            *(
                _ablate(
                    f"fusion_complexity_potential_{c}_s3",
                    f"linear_lr/potential_{c}_seeds3_5",
                    *POTENTIAL,
                    f"ablation.grid={{env.complexity: [{c}], fusion: [weighted], "
                    "reward.gaze_scale: [0.05]}",
                    "seed=3",
                )
                for c in ("complex", "simple")
            ),
            # seeds 6-14 of the two cells of the potential-shaped reward's contrast in complex
            # kitchens (15 seeds a cell: the 80% power that seeds 0-5 asked for)
            _ablate(
                "fusion_complexity_potential_complex_s6",
                "linear_lr/potential_complex_seeds6_14",
                *POTENTIAL,
                "ablation.grid={env.complexity: [complex], fusion: [weighted], "
                "reward.gaze_scale: [0.05]}",
                "seed=6",
                "ablation.seeds=9",
            ),
            _ablate(
                "fusion_complexity_none_complex_s6",
                "linear_lr/none_complex_seeds6_14",
                "ablation=fusion_complexity",
                "ablation.grid={env.complexity: [complex], fusion: [none], reward.gaze_scale: [0.0]}",
                "seed=6",
                "ablation.seeds=9",
            ),
            # channel and bottleneck fusion in complex and simple kitchens, same gaze model
            _ablate("fusion_complexity_conv", "linear_lr/conv", "ablation=fusion_complexity_conv"),
            _ablate(
                "fusion_complexity_conv_simple",
                "linear_lr/conv_simple",
                "ablation=fusion_complexity_conv",
                "ablation.base=['gaze=learned','env.complexity=simple']",
            ),
        ],
    ),
    "tagil": Step(
        "tagil",
        10.5,
        [
            # Table 1 at 10 seeds: the gaze study alone
            _ablate(
                "tagil_breakout",
                "table1_breakout",
                "ablation=tagil",
                "ablate.studies=[gaze]",
                "dataset.game=Breakout",
                TAGIL_GAZE_BASE,
            ),
            # Table 2 at the paper's budget and its 10 runs, on the preset's own settings, seed by
            # seed (2 h 17 min for 8 seeds on the Zen 5 "AMD EPYC"; about 3.5 h on the Xeon)
            _ablate(
                "tagil_breakout_paper",
                "table2_breakout_paper_budget",
                "ablation=tagil",
                "dataset.game=Breakout",
                "ablate.order=seeds",
            ),
            # MsPacman's Table 1 at 10 seeds, alone and without the collapse check (it guards
            # Table 2; 3 of the 10 heads would trip it)
            _ablate(
                "tagil_mspacman_t1",
                "table1_mspacman",
                "ablation=tagil",
                "ablate.studies=[gaze]",
                "dataset.game=MsPacman",
                "ablate.order=seeds",
                "ablation.studies.gaze.base=['dataset=atari_head']",
            ),
            # the same on the 30-trial set that MsPacman's Table 2 would need (20 runs of 10-13 min, about 2 h
            # at 2 jobs on the Zen 5 "AMD EPYC")
            _ablate(
                "tagil_mspacman30_t1",
                "table1_mspacman30",
                "ablation=tagil",
                "ablate.studies=[gaze]",
                "dataset.game=MsPacman",
                "dataset.synth.trials=30",
                "ablate.order=seeds",
                "ablation.studies.gaze.base=['dataset=atari_head']",
            ),
            _ablate(
                "tagil_breakout3",
                "table2_breakout_3seeds",
                "ablation=tagil",
                "ablation.seeds=3",
                "dataset.game=Breakout",
                _tagil_base("bc.epochs=80"),
                TAGIL_GAZE_BASE,
            ),
            # both tables on MsPacman, 3 seeds, the same 80-epoch cap
            # (its seed-2 T-Gaze head fails the collapse check, which stops it after Table 1)
            _ablate(
                "tagil_mspacman3",
                "mspacman_3seeds",
                "ablation=tagil",
                "ablation.seeds=3",
                "dataset.game=MsPacman",
                _tagil_base("bc.epochs=80"),
                TAGIL_GAZE_BASE,
                may_stop=True,
            ),
        ],
    ),
    "bench": Step("bench/data", 0.2, [Command(["bench", "suite=all"])]),
}


def git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip()
    except OSError:
        return "unknown"


def machine() -> dict:
    sys.path.insert(0, str(ROOT))
    from gazebench.runtime.machine import machine_info

    return machine_info()


def run_gazebench(args: list[str], log: Path, env: dict, check: bool = True) -> str:
    """Run one gazebench command (its output to `log`); return its run dir ("" where it failed
    and `check` is false)."""
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as f:
        f.write(f"\n$ gazebench {' '.join(args)}\n")
        f.flush()
        p = subprocess.run([*GAZEBENCH, *args], stdout=subprocess.PIPE, stderr=f, text=True,
                           cwd=ROOT, env=env)  # fmt: skip
        f.write(p.stdout)
    if p.returncode and not check:
        return ""
    if p.returncode:
        raise SystemExit(
            f"make results: failed ({p.returncode}): gazebench {' '.join(args)}; see {log}"
        )
    last = [ln for ln in p.stdout.splitlines() if ln.startswith("run_dir=")]
    return last[-1].removeprefix("run_dir=") if last else ""


def _named(runs: Path, command: str, name: str) -> list[Path]:
    base = runs / command
    return sorted(base.glob(f"*_{name}")) if base.exists() else []


def run_command(cmd: Command, runs: Path, log: Path, env: dict, extra: list[str]) -> Path | None:
    args = [*cmd.args, f"paths.runs_dir={runs}", *extra]
    if cmd.kind == "gaze":
        done = [d for d in _named(runs, "train-gaze", cmd.name) if (d / "gaze.pt").exists()]
        if done:
            return done[-1]
    if cmd.kind == "ablate":
        dirs = _named(runs, "ablate", cmd.name)
        if dirs and (dirs[-1] / "summary.json").exists():
            return dirs[-1]
        if dirs:  # stopped: finish it (its finished runs are kept)
            args = ["ablate", f"resume={dirs[-1]}", f"paths.runs_dir={runs}"]
    out = run_gazebench(args, log, env, check=not cmd.may_stop)
    if not out and cmd.may_stop:  # stopped by a check: report what finished
        started = _named(runs, "ablate", cmd.name)
        if not started:  # it failed before it began: nothing to report
            raise SystemExit(f"make results: failed: gazebench {' '.join(args)}; see {log}")
        stopped = started[-1]
        report = Path(run_gazebench(["report", str(stopped), f"paths.runs_dir={runs}"], log, env))
        for f in stopped.glob("ablate.json"):
            shutil.copy2(f, report / f.name)
        return report
    return Path(out) if out else None


_ABLATE_FILES = ("ablation*.md", "ablation*.csv", "ablation*.png", "runs*.csv", "ablate.json")


def copy_outputs(cmd: Command, run_dir: Path | None, dest: Path) -> list[str]:
    """The small files of a finished command into `dest` (created); their names."""
    if run_dir is None:
        return []
    target = dest / cmd.out if cmd.out else dest
    target.mkdir(parents=True, exist_ok=True)
    copied = []
    if cmd.kind == "ablate":
        for pattern in _ABLATE_FILES:
            for f in sorted(run_dir.glob(pattern)):
                shutil.copy2(f, target / f.name)
                copied.append(str(target / f.name))
        src, name = run_dir / "summary.json", "ablate_summary.json"
    else:
        label = cmd.name or cmd.args[0]
        src, name = run_dir / "summary.json", f"{label}_summary.json"
    if src.exists():
        shutil.copy2(src, target / name)
        copied.append(str(target / name))
    return copied


def run_step(name: str, step: Step, work: Path, docs: Path, extra: list[str], force: bool):
    dest = docs / step.folder
    marker = work / name / "done.json"
    if marker.exists() and not force:
        print(f"make results: {name}: done before ({marker}); --force reruns it")
        return
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    runs, log = work / name / "runs", work / name / "log.txt"
    started = time.time()
    copied: list[str] = []
    if step.script is not None:
        dest.mkdir(parents=True, exist_ok=True)
        args = [sys.executable, str(ROOT / step.script[0]), *step.script[1:]]
        args += ["--work", str(work / name), "--out", str(dest), *extra]
        log.parent.mkdir(parents=True, exist_ok=True)
        with log.open("a") as f:
            if subprocess.run(args, stdout=f, stderr=f, cwd=ROOT, env=env).returncode:
                raise SystemExit(f"make results: {name} failed; see {log}")
        copied = sorted(str(p) for p in dest.iterdir() if p.is_file())
    else:
        for cmd in step.commands:
            print(f"make results: {name}: gazebench {' '.join(cmd.args)}", flush=True)
            copied += copy_outputs(cmd, run_command(cmd, runs, log, env, extra), dest)
    record = {
        "step": name,
        "commit": git_commit(),
        "machine": machine(),
        "wall_s": round(time.time() - started, 1),
        "finished": time.strftime("%Y-%m-%d %H:%M:%S"),
        "commands": [["gazebench", *c.args] for c in step.commands] or [step.script],
        "extra_overrides": extra,
        "files": copied,
    }
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "make_results.json").write_text(json.dumps(record, indent=2) + "\n")
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(json.dumps(record, indent=2) + "\n")
    print(f"make results: {name}: {record['wall_s']:.0f} s, {len(copied)} files in {dest}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", choices=sorted(STEPS), help="these steps only")
    ap.add_argument("--dry-run", action="store_true", help="print the commands and estimates")
    ap.add_argument("--force", action="store_true", help="rerun steps that finished before")
    ap.add_argument("--work", type=Path, default=ROOT / "runs" / "results")
    ap.add_argument("--docs", type=Path, default=ROOT / "docs" / "results")
    ap.add_argument(
        "overrides", nargs="*", help="extra overrides for every command (e.g. debug=tiny)"
    )
    args = ap.parse_args(argv)
    names = args.only or list(STEPS)
    if args.dry_run:
        for name in names:
            step = STEPS[name]
            print(f"{name} -> docs/results/{step.folder} (about {step.hours:g} h on 2 cores)")
            for cmd in step.commands:
                print(f"  gazebench {' '.join(cmd.args)} {' '.join(args.overrides)}".rstrip())
            if step.script:
                print(f"  {' '.join(step.script)} {' '.join(args.overrides)}".rstrip())
        total = sum(STEPS[n].hours for n in names)
        print(f"total: about {total:g} h on 2 cores (Intel Xeon @ 2.00GHz)")
        return 0
    for name in names:
        run_step(name, STEPS[name], args.work, args.docs, list(args.overrides), args.force)
    return 0


if __name__ == "__main__":
    sys.exit(main())
