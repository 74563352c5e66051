"""Where runs execute (issue 10 §3): `ablate.launcher=local|slurm|submitit_local` and a sweep's
`hydra/launcher=joblib|submitit_local|submitit_slurm`. The bad inputs here; the real Slurm
cluster in tests/test_slurm.py (`make test-slurm`)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from test_cli import run_dirs

from gazebench import cli

# 2 runs (fov 30 and 90, one seed, 2 eval episodes) at debug=tiny, with one CPU a job
TWO_RUNS = [
    "ablate",
    "ablation=fov",
    "debug=tiny",
    "ablation.grid={env.fov_deg:[30,90],backbone:[nature_cnn]}",
    "ablation.seeds=1",
    "ablation.eval_episodes=2",
    "ablation.compare=[]",
    "ablate.slurm.cpus_per_task=1",
]


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["ablate", "ablation=fov", "debug=tiny", "launcher=pbs"], "ablate.launcher='pbs'"),
        (
            ["ablate", "ablation=fov", "debug=tiny", "ablate.slurm.timeout_min=0"],
            None,  # local: the slurm block is not read
        ),
        (["sweep", "debug=tiny", "seed=0,1", "hydra/launcher=ray"], "hydra/launcher=ray"),
    ],
)
def test_a_bad_launcher_exits_2_in_one_line(argv, needle, capsys, runs_dir):
    if needle is None:  # not bad: validated only when a submitit launcher reads it
        from conftest import make_cfg

        from gazebench.tasks import ablate

        ablate.validate(make_cfg("ablate", argv[1:3] + ["ablate.slurm.timeout_min=0"], runs_dir))
        return
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert run_dirs(runs_dir) == []


@pytest.mark.parametrize(
    "argv",
    [
        ["sweep", "debug=tiny", "seed=0,1", "hydra/launcher=submitit_slurm"],
        ["ablate", "ablation=fov", "debug=tiny", "launcher=slurm"],
    ],
    ids=["sweep", "ablate"],
)
def test_slurm_without_sbatch_exits_2_in_one_line(argv, capsys, runs_dir, monkeypatch):
    from gazebench.tasks import launchers

    monkeypatch.setattr(launchers.shutil, "which", lambda name: None)  # as off a cluster
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "no sbatch on PATH" in err and "Traceback" not in err
    assert run_dirs(runs_dir) == []


def test_a_missing_launcher_plugin_names_the_extra(monkeypatch):
    import importlib.util

    from gazebench.runtime.errors import ConfigError
    from gazebench.tasks.launchers import check_hydra_launcher

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util,
        "find_spec",
        lambda name, *a: None if name.startswith("hydra_plugins.hydra_joblib") else real(name, *a),
    )
    with pytest.raises(ConfigError, match=r"hydra/launcher=joblib needs .*gazebench\[slurm\]"):
        check_hydra_launcher(["hydra/launcher=joblib"])
    check_hydra_launcher(["hydra/launcher=basic", "seed=1"])


def test_ablate_launcher_short_form_stays_the_ablations():
    args = cli._ablate_args(["ablation=fov", "launcher=submitit_local", "env.complexity=complex"])
    assert "ablate.launcher=submitit_local" in args
    assert args[-1] == "overrides=['env.complexity=complex']"


@pytest.mark.slow  # 2 tiny runs through submitit's local executor, then report
def test_an_ablation_runs_its_cells_as_submitit_jobs_and_report_reads_them(tmp_path, capsys):
    runs = tmp_path / "runs"
    assert cli.main([*TWO_RUNS, "launcher=submitit_local", f"paths.runs_dir={runs}"]) == 0
    (ablate_dir,) = (runs / "ablate").iterdir()
    logs = sorted((ablate_dir / ".submitit").glob("*_log.out"))
    assert len(logs) == 2  # one submitit job per run
    for run in ("0", "1"):
        summary = json.loads((ablate_dir / run / "eval" / "summary.json").read_text())
        assert 0.0 <= summary["metrics"]["eval/success_rate"] <= 1.0
        assert (
            json.loads((ablate_dir / run / "summary.json").read_text())["machine"]["torch_threads"]
            == 1
        )
    capsys.readouterr()
    assert cli.main(["report", f"dir={ablate_dir}", f"paths.runs_dir={runs}"]) == 0
    assert "env.fov_deg" in capsys.readouterr().out
    assert Path(ablate_dir / "ablation.md").is_file()


@pytest.mark.slow  # 2 tiny cells in 2 joblib (loky) workers, each with 2 env worker processes
def test_a_joblib_sweep_runs_cells_whose_envs_have_their_own_worker_processes(tmp_path):
    """loky's start method is inherited by spawned children, which cannot set it: the env
    workers start under plain spawn (the pitfall: "cannot find context for 'loky'")."""
    runs = tmp_path / "runs"
    argv = ["sweep", "debug=tiny", "seed=0,1", "env.workers=2", "hydra/launcher=joblib"]
    assert cli.main([*argv, "hydra.launcher.n_jobs=2", f"paths.runs_dir={runs}"]) == 0
    (sweep,) = (runs / "train-ppo" / "multirun").iterdir()
    for cell in ("0", "1"):
        summary = json.loads((sweep / cell / "summary.json").read_text())
        assert summary["frames"] >= 256
