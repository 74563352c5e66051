"""The tiny TAGIL ablation: Table 1 (gaze IoU, agil vs tgaze) and Table 2 (accuracy, game score
and the t-test), on data named once (`dataset.*`) for both studies; each policy cell's gaze net
from its own gaze run; a collapsed difficulty head fails its cell."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from gazebench.gaze.data.atari_synth import write_atari_head_synth
from gazebench.runtime.errors import ConfigError
from gazebench.tasks import ablate

# The preset's gaze base without its collapse check: 2-epoch heads on 120 frames may collapse.
_NO_CHECK = "ablation.studies.gaze.base=['dataset=atari_head']"
# The policy cells' base with 2 of the preset's 10 rollouts (the test's time).
_TWO_ROLLOUTS = "ablation.base=['experiment=tagil_paper','eval.rollouts=2']"


def _download(tmp_path: Path) -> Path:
    """An Atari-HEAD-format root, as a download would be (it names the game "breakout")."""
    root = tmp_path / "atari_head"
    write_atari_head_synth(root, game="Breakout", trials=3, frames=40, seed=0)
    return root


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_tiny_tagil_ablation_on_a_download_writes_both_tables(tiny_cfg, tmp_path):
    root = _download(tmp_path)
    overrides = ["debug=tiny", f"dataset.root={root}", "dataset.game=breakout"]
    cfg = tiny_cfg(
        ["ablation=tagil", "ablation.seeds=2", _NO_CHECK, "ablate.jobs=1", _TWO_ROLLOUTS]
        + [f"overrides={overrides}".replace(" ", "")],
        sub="ab",
        config_name="ablate",
    )
    ablate.validate(cfg)
    result = ablate.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    # gaze study (agil, tgaze) then bc/agil/tagil, 2 seeds each
    assert result["runs"] == 2 * 2 + 3 * 2
    table1 = (run_dir / "ablation_gaze.md").read_text()
    assert "agil" in table1 and "tgaze" in table1
    header = next(line for line in table1.splitlines() if line.startswith("| gaze_model |"))
    assert (
        header.startswith("| gaze_model | iou_tagil mean ± std |")
        and "| iou@0.3 mean ± std |" in header
    )
    assert "predicted_hard mean" in header and "true_hard mean" in header
    table2 = (run_dir / "ablation.md").read_text()
    assert "tagil" in table2 and "accuracy" in table2 and "score" in table2
    assert "Welch t-test" in table2
    tests = result["studies"]["main"]["tests"]
    assert len(tests) == 1 and tests[0]["n_a"] == 2 and tests[0]["n_b"] == 2
    # every cell of both studies read the one root; the policy cells trained as the paper
    for job in range(10):
        job_cfg = OmegaConf.load(run_dir / str(job) / ".hydra" / "config.yaml")
        assert job_cfg.dataset.root == str(root) and job_cfg.dataset.game == "breakout"
        if job >= 4:
            assert job_cfg.bc.monitor == "loss" and job_cfg.bc.patience == 40
            assert job_cfg.bc.epochs == 2 and job_cfg.eval.rollouts == 2  # debug=tiny: short
    # jobs 0-1: agil gaze runs, 2-3: tgaze; 4-5 bc (no gaze net), 6-7 agil, 8-9 tagil
    for job, gaze_run in ((4, None), (5, None), (6, 0), (7, 1), (8, 2), (9, 3)):
        text = (run_dir / str(job) / ".hydra" / "overrides.yaml").read_text()
        if gaze_run is None:
            assert "gaze.checkpoint" not in text
        else:
            assert f"gaze.checkpoint={run_dir / str(gaze_run)}" in text
    rows = result["studies"]["main"]["table"]
    assert all(r["score_mean"] == r["score_mean"] for r in rows)  # rollouts ran: not NaN
    summary = OmegaConf.load(run_dir / "9" / "summary.json")
    assert summary.metrics["eval/episodes"] == 2 and summary.best_epoch in (1, 2)


def test_the_preset_trains_as_the_paper_and_rolls_out_10_episodes(tiny_cfg):
    from conftest import make_cfg

    cfg = tiny_cfg(["ablation=tagil"], sub="ab", config_name="ablate")
    cell = make_cfg("train_tagil", [*cfg.ablation.base, "imitation=tagil"], Path("unused"))
    assert (cell.bc.epochs, cell.bc.monitor, cell.bc.patience) == (1000, "loss", 40)
    assert cell.eval.rollouts == 10 and cell.imitation.hard_weight == 2.0


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_a_collapsed_difficulty_head_fails_its_cell(tiny_cfg, tmp_path, capsys):
    """The preset's gaze base sets difficulty.min_predicted_hard_ratio; a T-Gaze run under it
    fails, the ablation says so in one line and stops before the policy cells."""
    preset = OmegaConf.load(Path(ablate.__file__).parents[2] / "conf" / "ablation" / "tagil.yaml")
    assert "difficulty.min_predicted_hard_ratio=0.25" in preset.studies.gaze.base
    root = _download(tmp_path)
    impossible = "ablation.studies.gaze.base=['dataset=atari_head','difficulty.min_predicted_hard_ratio=1000']"
    cfg = tiny_cfg(
        ["ablation=tagil", "ablation.seeds=1", impossible, "ablate.jobs=1"]
        + [f"overrides=['debug=tiny','dataset.root={root}']"],
        sub="ab",
        config_name="ablate",
    )
    ablate.validate(cfg)
    with pytest.raises(SystemExit) as e:
        ablate.run(cfg)
    assert e.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "1 of 2 runs of study gaze failed (run 1:" in err
    assert "difficulty head has collapsed" in err and "min_predicted_hard_ratio=1000" in err
    run_dir = Path(cfg.paths.output_dir)
    assert (run_dir / "0" / "summary.json").is_file()  # agil: no head to check
    assert not (run_dir / "1" / "summary.json").is_file() and not (run_dir / "2").exists()


def _checkpoint_from(**src) -> OmegaConf:
    preset = OmegaConf.load(Path(ablate.__file__).parents[2] / "conf" / "ablation" / "tagil.yaml")
    preset.checkpoint_from = OmegaConf.create({"key": "gaze.checkpoint", "study": "gaze", **src})
    return preset


def test_checkpoint_from_maps_each_policy_to_its_gaze_cell():
    ab = _checkpoint_from(
        factor="imitation", cells={"agil": {"gaze_model": "agil"}, "tagil": {"gaze_model": "tgaze"}}
    )
    ablate._validate_checkpoint_from(ab)
    got = {p: ablate._source_cell(ab, {"imitation": p}) for p in ("bc", "agil", "tagil")}
    assert got["bc"] is None and dict(got["agil"]) == {"gaze_model": "agil"}
    assert dict(got["tagil"]) == {"gaze_model": "tgaze"}
    one = _checkpoint_from(cell={"gaze_model": "tgaze"})  # the older form: one cell for all
    ablate._validate_checkpoint_from(one)
    assert dict(ablate._source_cell(one, {"imitation": "bc"})) == {"gaze_model": "tgaze"}


@pytest.mark.parametrize(
    ("src", "needle"),
    [
        (
            {"factor": "imitation", "cells": {"agill": {"gaze_model": "agil"}}},
            "cells.agill: not a value of imitation",
        ),
        (
            {"factor": "polcy", "cells": {"agil": {"gaze_model": "agil"}}},
            "factor='polcy': must be a factor",
        ),
        (
            {"factor": "imitation", "cells": {"agil": {"gaze_model": "resnet"}}},
            "gaze_model=resnet is not a cell of study gaze",
        ),
        (
            {"study": "gazes", "cell": {"gaze_model": "agil"}},
            "study='gazes': must be one of the studies",
        ),
        ({}, "needs cell:"),
    ],
)
def test_a_bad_checkpoint_from_is_one_line_naming_the_field(src, needle):
    with pytest.raises(ConfigError, match="ablation.checkpoint_from") as err:
        ablate._validate_checkpoint_from(_checkpoint_from(**src))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_demos_override_names_the_dataset_key(tiny_cfg):
    cfg = tiny_cfg(
        ["ablation=tagil", "overrides=['demos.synthetic.frames=30']"],
        sub="ab",
        config_name="ablate",
    )
    with pytest.raises(ConfigError) as err:
        ablate.validate(cfg)
    assert str(err.value) == (
        "demos.synthetic.frames: demos.* is deprecated and reaches no train-gaze cell; "
        "use dataset.synth.frames"
    )


def test_ablate_studies_picks_studies_and_keeps_the_run_numbers(tiny_cfg, tmp_path):
    cfg = tiny_cfg(
        ["ablation=tagil", "ablation.seeds=2", "ablate.studies=[gaze]"],
        sub="ab",
        config_name="ablate",
    )
    ablate.validate(cfg)
    plan = ablate._all_jobs(cfg, tmp_path / "ab")
    assert [name for name, _, _ in plan] == ["gaze"]
    assert [j.index for j in plan[0][2]] == [0, 1, 2, 3]
    cfg.ablate.studies = None
    plan = ablate._all_jobs(cfg, tmp_path / "ab")
    assert [(name, [j.index for j in jobs]) for name, _, jobs in plan] == [
        ("gaze", [0, 1, 2, 3]),
        ("main", [4, 5, 6, 7, 8, 9]),
    ]


@pytest.mark.parametrize(
    "value, message",
    [
        ("[main]", "study main reads the checkpoints of study gaze; list gaze too"),
        (
            "[table1]",
            "'table1' is not a study of this preset; must be null (all) or a list of gaze, main",
        ),
        ("[]", "ablate.studies=[]: must be null (all) or a list of gaze, main"),
        ("gaze", "ablate.studies='gaze': must be null (all) or a list of gaze, main"),
    ],
)
def test_a_bad_ablate_studies_is_one_clear_error(tiny_cfg, value, message):
    cfg = tiny_cfg(["ablation=tagil", f"ablate.studies={value}"], sub="ab", config_name="ablate")
    with pytest.raises(ConfigError, match=re.escape(message)):
        ablate.validate(cfg)


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_table1_alone_then_resumed_with_every_study(tiny_cfg, tmp_path):
    """ablate.studies=[gaze] runs Table 1 alone and tables it; resumed with ablate.studies=null
    the policy cells run and read those gaze runs, which do not run again."""
    root = _download(tmp_path)
    overrides = ["debug=tiny", f"dataset.root={root}", "dataset.game=breakout"]
    args = ["ablation=tagil", "ablation.seeds=1", _NO_CHECK, "ablate.jobs=1", _TWO_ROLLOUTS]
    args.append(f"overrides={overrides}".replace(" ", ""))
    cfg = tiny_cfg([*args, "ablate.studies=[gaze]"], sub="ab", config_name="ablate")
    ablate.validate(cfg)
    result = ablate.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    assert (
        list(result["studies"]) == ["gaze"]
        and result["table"] == result["studies"]["gaze"]["table"]
    )
    assert (run_dir / "ablation_gaze.md").is_file() and not (run_dir / "ablation.md").exists()
    assert sorted(p.name for p in run_dir.glob("*/summary.json")) == ["summary.json"] * 2
    assert not (run_dir / "2").exists()
    stamp = (run_dir / "0" / "summary.json").stat().st_mtime_ns
    (run_dir / ".hydra").mkdir(exist_ok=True)  # as Hydra writes it for `gazebench ablate`
    OmegaConf.save(cfg, run_dir / ".hydra" / "config.yaml", resolve=False)

    again = tiny_cfg([*args, f"resume={run_dir}"], sub="ab2", config_name="ablate")
    ablate.validate(again)
    result = ablate.run(again)
    assert list(result["studies"]) == ["gaze", "main"]
    assert (run_dir / "0" / "summary.json").stat().st_mtime_ns == stamp  # not rerun
    assert (
        "gaze.checkpoint=" + str(run_dir / "0")
        in (run_dir / "3" / ".hydra" / "overrides.yaml").read_text()
    )
    assert (run_dir / "ablation.md").is_file()
