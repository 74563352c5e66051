"""The CLI: dispatch, aliases, help, and one-line errors that leave no run dir behind."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from gazebench import cli
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import execute
from gazebench.runtime.rundir import unique_dir


def run_dirs(root: Path) -> list[Path]:
    return (
        [p for p in root.rglob("*") if p.is_dir() and (p / ".hydra").exists()]
        if root.exists()
        else []
    )


def test_help_lists_every_command_with_a_description(capsys):
    assert cli.main(["--help"]) == 0
    out = capsys.readouterr().out
    for name, task in cli.TASKS.items():
        line = next(li for li in out.splitlines() if li.strip().startswith(name + " "))
        assert task.description in line
    assert cli.main([]) == 0
    assert "train-ppo" in capsys.readouterr().out


def test_unknown_command_exits_2_and_lists_valid_ones(capsys):
    assert cli.main(["trian-ppo"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "trian-ppo" in err and "train-ppo" in err and "bench" in err


@pytest.mark.parametrize("argv", [["train"], ["train", "foo"]])
def test_train_alone_names_what_it_can_train(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "gazebench: error: train needs one of ppo, gaze, tagil: train ppo|gaze|tagil "
        "(the commands train-ppo, train-gaze, train-tagil)"
    )


def test_report_tables_finished_runs(tiny_cfg, capsys):
    from gazebench.tasks import report, train_ppo

    for seed in (0, 1):
        train_ppo.run(
            tiny_cfg(["train.total_frames=128", f"seed={seed}"], sub=f"runs/train-ppo/r{seed}")
        )
    root = tiny_cfg(sub="x").paths.output_dir.rsplit("/", 1)[0] + "/runs"
    cfg = tiny_cfg([f"dir={root}"], sub="report", config_name="report")
    report.validate(cfg)
    out = report.run(cfg)
    assert out["runs"] == 2
    md = (Path(cfg.paths.output_dir) / "report.md").read_text()
    assert "train-ppo/r0" in md and "train-ppo/r1" in md and "train/episode_reward" in md


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["train", "ppo", "x=1"], ("train-ppo", ["x=1"])),
        (["train", "gaze"], ("train-gaze", [])),
        (["train", "tagil", "-m"], ("train-tagil", ["-m"])),
        (["eval", "episodes=3"], ("eval", ["episodes=3"])),
    ],
)
def test_aliases(argv, expected):
    assert cli._split_command(argv) == expected


def test_alias_runs_the_same_config(capsys, restore_argv):
    cli.main(["train", "ppo", "--cfg", "job", "fusion=none"])
    alias_out = capsys.readouterr().out
    cli.main(["train-ppo", "--cfg", "job", "fusion=none"])
    assert capsys.readouterr().out == alias_out
    assert "task_name: train-ppo" in alias_out


@pytest.mark.slow  # a subprocess of the installed entry point
def test_installed_entry_point_prints_config():
    exe = Path(sys.executable).parent / "gazebench"
    out = subprocess.run(
        [str(exe), "train", "ppo", "--cfg", "job"], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert "task_name: train-ppo" in out.stdout and "fov_deg: 90" in out.stdout


def _write_corrupt(path: Path) -> Path:
    path.write_bytes(b"PK\x03\x04 this is not a checkpoint")
    return path


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train-ppo", "fusion=nope"], "none"),
        (["train-ppo", "backbone=vgg"], "impala, nature_cnn, onnx, oracle_boxes, resnet18"),
        # capabilities and shapes, checked at config time (issue 9 §1, §6)
        (
            ["train-ppo", "fusion=channel", "gaze=saliency", "backbone=vit_b_16"],
            "fusion=channel needs a backbone with conv1 surgery, which ViTBackbone has not; "
            "backbones that have it: convnext_tiny, efficientnet_b0, impala, nature_cnn",
        ),
        (
            ["train-ppo", "fusion=bottleneck", "gaze=saliency", "backbone=dino_vits16"],
            "needs a backbone with a spatial feature map",
        ),
        (["train-ppo", "backbone=vit_b_16", "env.resolution=84"], "multiple of 16"),
        (
            ["train-ppo", "backbone.frozen=true", "fusion=weighted", "gaze=saliency"],
            "use fusion=none",
        ),
        (["train-ppo", "backbone.frozen=maybe"], "backbone.frozen='maybe'"),
        (["train-ppo", "policy.critic_hidden_sizes=[0]"], "policy.critic_hidden_sizes=[0]"),
        (["train-ppo", "policy.activation=swish"], "policy.activation='swish'"),
        (["train-ppo", "backbone=resnet18", "backbone.arch=resnet101"], "backbone.arch"),
        (["train-ppo", "env=atari2600"], "kitchen"),
        (["train-ppo", "env.fov_deg=0"], "env.fov_deg"),
        (["train-ppo", "env.resolution=-1"], "env.resolution"),
        # issue 10 §5: the worker pool
        (["train-ppo", "env.workers=0"], "env.workers=0: must be a positive divisor"),
        (["train-ppo", "env.num_envs=4", "env.workers=8"], "env.workers=8: must be a positive"),
        (["train-ppo", "env.double_buffer=maybe"], "env.double_buffer='maybe': must be true"),
        # wide frames and box observations (issue 9 §3, §6)
        (["train-ppo", "env.width=0"], "env.width=0: must be null (= env.resolution)"),
        (
            ["train-ppo", "env.width=96", "env.height=32", "fusion=weighted", "gaze=saliency"],
            "wide frames take fusion=none",
        ),
        (
            ["train-ppo", "env.width=96", "env.height=32", "gaze=saliency"],
            "wide frames take gaze=none",
        ),
        (
            ["train-ppo", "env.width=96", "env.height=32", "backbone=vit_b_16"],
            "position embedding is square",
        ),
        (
            ["train-ppo", "backbone=fasterrcnn_mobilenet_v3", "backbone.frozen=false"],
            "fasterrcnn_mobilenet_v3_large_fpn gives boxes, which carry no gradient",
        ),
        (["train-ppo", "backbone=oracle_boxes", "backbone.top_k=0"], "backbone.top_k=0"),
        (["train-ppo", "backbone=retinanet_resnet50", "backbone.nms_iou=2"], "backbone.nms_iou=2"),
        (
            ["train-ppo", "backbone=retinanet_resnet50", "backbone.weights=COCO_V1"],
            "retinanet_resnet50_fpn's weights are not in torch's cache",
        ),
        (["train-ppo", "env.complexity=huge"], "simple, cluttered, complex"),
        (["train-ppo", "algo.advantage_norm=global"], "algo.advantage_norm='global'"),
        (["train-ppo", "algo.value_loss=huber"], "algo.value_loss='huber'"),
        (["eval", "checkpoint=/no/such/run"], "no such file"),
        (["eval"], "checkpoint is required"),
        (["train-ppo", "no_such_key=1"], "no_such_key"),
        (["train-ppo", "train.device=tpu"], "train.device='tpu': must be one of cpu, cuda"),
        (["train-gaze", "train.device=gpu0"], "train.device='gpu0': must be one of"),
        (["train-tagil", "train.device=gpu0"], "train.device='gpu0': must be one of"),
        (
            ["train-ppo", "fusion=weighted", "gaze=observer", "fusion.upsample=cubic"],
            "fusion.upsample",
        ),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_run_dir(argv, needle, capsys, runs_dir):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert needle in err
    assert "Traceback" not in err
    assert run_dirs(runs_dir) == []


def test_corrupt_checkpoint_exits_2(tmp_path, capsys, runs_dir):
    bad = _write_corrupt(tmp_path / "latest.pt")
    assert cli.main(["eval", f"checkpoint={bad}"]) == 2
    err = capsys.readouterr().err
    assert "not a readable checkpoint" in err and str(bad) in err
    torch.save({"weights": 1}, tmp_path / "foreign.pt")
    assert cli.main(["eval", f"checkpoint={tmp_path / 'foreign.pt'}"]) == 2
    assert "not a gazebench checkpoint" in capsys.readouterr().err
    assert run_dirs(runs_dir) == []


def test_failed_task_removes_its_run_dir_and_exits_2(tmp_path, capsys):
    run_dir = Path(unique_dir(str(tmp_path / "runs" / "x")))
    cfg = OmegaConf.create({"paths": {"output_dir": str(run_dir)}})

    def bad_run(c):
        (run_dir / "metrics.jsonl").write_text("{}\n")
        raise ConfigError("env.fov_deg=0: must be in (0, 180)")

    with pytest.raises(SystemExit) as exc:
        execute(cfg, bad_run)
    assert exc.value.code == 2
    assert not run_dir.exists()
    assert capsys.readouterr().err.strip() == "gazebench: error: env.fov_deg=0: must be in (0, 180)"


def test_run_dirs_are_never_reused(tmp_path):
    a = unique_dir(str(tmp_path / "r" / "2026-01-01_00-00-00_ppo"))
    os.environ.pop(
        next(k for k in os.environ if k.startswith("GAZEBENCH_RUNDIR_") and k.endswith("ppo"))
    )
    from gazebench.runtime import rundir

    rundir._CREATED.clear()
    b = unique_dir(str(tmp_path / "r" / "2026-01-01_00-00-00_ppo"))
    assert a != b and Path(a).is_dir() and Path(b).is_dir()


def test_ablate_passes_other_overrides_to_every_cell():
    args = cli._ablate_args(
        ["ablation=fov", "seed=3", "debug=tiny", "env.complexity=complex", "gaze=saliency"]
    )
    assert args[:3] == ["ablation=fov", "seed=3", "debug=tiny"]
    assert args[3] == "overrides=['debug=tiny','env.complexity=complex','gaze=saliency']"


@pytest.mark.parametrize(
    "old,new,shown",
    [
        ("reward=seed000", "reward=gaze_search", "GazeSearchReward"),
        ("reward=seed000,peekabot", "reward=gaze_search,peekabot", None),
    ],
)
def test_a_renamed_option_still_runs_and_says_its_new_name(old, new, shown, capsys):
    """The seed-000 names read as "RNG seed 0": renamed, the old spelling kept as an alias."""
    args = ["train-ppo", old, "--cfg", "job"] if shown else ["train-ppo", old]
    assert cli._renamed(args[1:2], "train-ppo") == [new]
    if shown:
        cli.main(args)
        out = capsys.readouterr()
        assert f"gazebench: note: {old} is deprecated; it is now {new}" in out.err
        assert shown in out.out


@pytest.mark.parametrize(
    "command,old,new",
    [
        ("train-gaze", "gaze_train.threads=1", "train.threads=1"),
        ("train-gaze", "gaze_train.device=cpu", "train.device=cpu"),
        ("train-tagil", "bc.keep_checkpoints=2", "train.keep_checkpoints=2"),
        ("train-tagil", "bc.tensorboard=false", "train.tensorboard=false"),
        ("train-gaze", "model=tgaze", "gaze_model=tgaze"),  # the group is conf/gaze_model/
        ("train-gaze", "model.width=8", "gaze_model.width=8"),
        ("train-tagil", "policy=tagil", "imitation=tagil"),  # its nets are conf/imitation/
        ("train-tagil", "policy.hard_weight=3.0", "imitation.hard_weight=3.0"),
    ],
)
def test_the_trainers_old_plumbing_keys_still_run_as_the_one_train_block(command, old, new, capsys):
    """One `train:` block for all three trainers: the old per-trainer spellings are rewritten,
    with one note, on the command line and in an ablation's cells."""
    from omegaconf import OmegaConf

    from gazebench.tasks.ablate import cell_overrides

    assert cli._renamed([old], command) == [new]
    cli.main([command, old, "--cfg", "job"])
    out = capsys.readouterr()
    assert f"gazebench: note: {old} is deprecated; it is now {new}" in out.err
    key, value = new.split("=")
    job = OmegaConf.create(out.out)
    got = OmegaConf.select(job, key)
    got = got.name if OmegaConf.is_dict(got) else got  # a group: the option's name
    assert str(got).lower() == value
    assert OmegaConf.select(job, old.split("=")[0]) is None  # the old key is gone
    ab = OmegaConf.create({"base": [old], "command": command})
    assert cell_overrides(ab, [], {}, 0) == [new, "seed=0"]


def test_policy_stays_the_ppo_heads_and_evals_policy_outside_train_tagil():
    for command in ("train-ppo", "eval", "bench", "ablate"):
        assert cli._renamed(["policy.memory=lstm"], command) == ["policy.memory=lstm"]
    assert cli._renamed(["policy=random"], "eval") == ["policy=random"]


def test_the_old_option_files_compose_to_the_new_ones(tmp_path):
    from conftest import make_cfg

    old = make_cfg("train_ppo", ["reward=seed000"], tmp_path / "a")
    assert old.reward == make_cfg("train_ppo", ["reward=gaze_search"], tmp_path / "b").reward
    preset = make_cfg("ablate", ["ablation=seed000"], tmp_path / "c").ablation
    assert preset == make_cfg("ablate", ["ablation=fusion"], tmp_path / "d").ablation
    from gazebench.envs.kitchen.rewards import GazeSearchReward, Seed000Reward

    assert Seed000Reward is GazeSearchReward  # old run configs name the old class


@pytest.mark.parametrize(
    "argv,needle",
    [
        (["bench", "ppo", "algo.minibatch_size=99999"], "algo.minibatch_size=99999"),
        (["bench", "ppo", "algo.value_loss=huber"], "algo.value_loss='huber'"),
        (["train-ppo", "algo.max_grad_norm=0"], "algo.max_grad_norm"),
        (["train-ppo", "algo.entropy_coef=-1"], "algo.entropy_coef"),
    ],
)
def test_algo_values_are_checked_once_before_anything_runs(argv, needle, capsys, runs_dir):
    """algo.* is checked by one function (algos.ppo.validate_algo) for every command using it."""
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert run_dirs(runs_dir) == []


def test_eval_takes_env_overrides_on_the_command_line(capsys):
    """eval's `env:` is empty until overridden (it sits over the checkpoint's env): the README's
    `gazebench eval policy=random env.complexity=complex` must not need Hydra's `+`."""
    from omegaconf import OmegaConf

    assert cli.main(["eval", "policy=random", "env.complexity=complex", "--cfg", "job"]) == 0
    job = OmegaConf.create(capsys.readouterr().out)
    assert job.env.complexity == "complex"
    assert cli._open_env_override("+env.fov_deg=60") == "+env.fov_deg=60"
