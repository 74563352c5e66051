"""`make results` (issue 8 §4): every docs/results folder has a step that regenerates it, and a
step runs its commands into its own runs dir, copies their tables and summaries into docs, and
is skipped when rerun."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from conftest import load_script

ROOT = Path(__file__).resolve().parents[1]
make_results = load_script("make_results")


def test_every_results_folder_has_a_step_and_the_dry_run_prints_its_commands(capsys):
    folders = {p.name for p in (ROOT / "docs" / "results").iterdir() if p.is_dir()}
    covered = {step.folder.split("/")[0] for step in make_results.STEPS.values()}
    assert folders <= covered, f"no make results step for {sorted(folders - covered)}"
    assert make_results.main(["--dry-run"]) == 0
    out = capsys.readouterr().out
    for name, step in make_results.STEPS.items():
        assert f"{name} -> docs/results/{step.folder}" in out
    assert "gazebench ablate name=fusion_complexity ablation=fusion_complexity" in out
    assert "total: about" in out


# CI's time: the simple kitchens only, one seed a cell (4 runs instead of 24)
SMALL_GRID = (
    "ablation.grid={env.complexity: [simple], fusion: [none, weighted], "
    "reward.gaze_scale: [0.0, 0.05]}"
)


@pytest.mark.slow  # a train-gaze run and a 4-run ablation at debug=tiny
def test_a_step_runs_copies_its_tables_and_is_skipped_when_rerun(tmp_path, capsys, monkeypatch):
    # the step as make_results defines it (its train-gaze run and its first ablation), on a
    # smaller grid
    step = make_results.STEPS["fusion_complexity"]
    gaze, ablation = step.commands[0], step.commands[1]
    assert (gaze.kind, ablation.kind) == ("gaze", "ablate")
    small = dataclasses.replace(ablation, args=[*ablation.args, "ablation.seeds=1", SMALL_GRID])
    monkeypatch.setitem(
        make_results.STEPS, "fusion_complexity", dataclasses.replace(step, commands=[gaze, small])
    )
    args = ["--only", "fusion_complexity", "--work", str(tmp_path / "work")]
    args += ["--docs", str(tmp_path / "docs"), "debug=tiny"]
    assert make_results.main(args) == 0
    out = tmp_path / "docs" / "fusion_complexity"
    for name in ("ablation.md", "ablation.csv", "ablation_tests.csv", "runs.csv"):
        assert (out / ablation.out / name).is_file(), name  # the grid's sub-folder
    assert (out / "default_summary.json").is_file()  # the train-gaze run's
    record = json.loads((out / "make_results.json").read_text())
    assert record["extra_overrides"] == ["debug=tiny"] and record["wall_s"] > 0
    assert record["machine"]["cpu_model"]
    summary = json.loads((out / ablation.out / "ablate_summary.json").read_text())
    assert summary["runs_this_session"] == 4  # 2 fusions x 2 gaze rewards
    capsys.readouterr()
    assert make_results.main(args) == 0
    assert "done before" in capsys.readouterr().out


@pytest.mark.slow  # a tiny tagil ablation stopped by its check, then report: about 1 min
def test_an_ablation_stopped_by_its_check_is_reported_from_its_finished_runs(tmp_path, capsys):
    """A `may_stop` ablate that the tagil preset's collapse check stops (an impossible ratio
    here) does not fail the step: `gazebench report` tabulates the runs that finished, and
    those tables and the ablation's ablate.json are copied."""
    # 120 decisions a synthetic trial, not 500: the check needs finished runs, not good ones
    impossible = (
        "ablation.studies.gaze.base=['dataset=atari_head',"
        "'difficulty.min_predicted_hard_ratio=1000','dataset.synth.frames=120']"
    )
    args = ["ablate", "name=stops", "ablation=tagil", "ablation.seeds=1", "ablate.jobs=1"]
    args += [impossible, "overrides=['debug=tiny']"]
    step = make_results.Step(
        "stops", 0.1, [make_results.Command(args, "ablate", "stops", "", True)]
    )
    work, docs = tmp_path / "work", tmp_path / "docs"
    make_results.run_step("stops", step, work, docs, [], force=False)
    out = docs / "stops"
    for name in ("ablation_gaze.md", "runs_gaze.csv", "ablate.json"):
        assert (out / name).is_file(), name
    rows = (out / "runs_gaze.csv").read_text().splitlines()
    assert len(rows) == 2 and ",agil," in rows[1]  # the agil run finished; tgaze's was stopped
    assert json.loads((out / "ablate.json").read_text())["ablation"] == "tagil"
