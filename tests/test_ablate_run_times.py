"""ablate's reckoning of runs without a frame rate (train-gaze, train-tagil) from the finished
runs of their cell or study on this machine: the estimate a resumed ablation prints, and the
time left after each run."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest

from gazebench.runtime.machine import machine_info
from gazebench.tasks import ablate
from gazebench.tasks.run_times import RunTimes, cell_key, from_runs, run_seconds


def _finish(run_dir: Path, machine: dict, **times: float) -> None:
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "summary.json").write_text(json.dumps({"machine": machine, **times}))


@pytest.fixture(scope="module")
def machine() -> dict:
    return machine_info()


def test_a_finished_runs_time_is_its_longest_wall_time_plus_its_eval(tmp_path, machine):
    _finish(tmp_path / "a", machine, wall_s=500.0, session_wall_s=600.0)  # rollouts after training
    assert run_seconds(tmp_path / "a", machine) == 600.0
    _finish(tmp_path / "b", machine, wall_s=900.0, session_wall_s=300.0)  # resumed: 900 in all
    assert run_seconds(tmp_path / "b", machine) == 900.0
    _finish(tmp_path / "c", machine, wall_s=100.0)
    _finish(tmp_path / "c" / "eval", machine, wall_s=20.0)
    assert run_seconds(tmp_path / "c", machine) == 120.0


def test_runs_of_another_machine_or_without_a_time_say_nothing(tmp_path, machine):
    other = {**machine, "cpu_model": "Some Other CPU"}
    _finish(tmp_path / "other", other, wall_s=100.0)
    _finish(tmp_path / "untimed", machine)
    (tmp_path / "corrupt").mkdir()
    (tmp_path / "corrupt" / "summary.json").write_text("{not json")
    for name in ("other", "untimed", "corrupt", "absent"):
        assert run_seconds(tmp_path / name, machine) is None, name


def test_a_run_is_reckoned_by_its_cell_else_its_study_never_another_study():
    times = RunTimes()
    times.add(cell_key("gaze", {"gaze_model": "agil"}), 100)
    times.add(cell_key("gaze", {"gaze_model": "agil"}), 200)
    times.add(cell_key("gaze", {"gaze_model": "tgaze"}), 600)
    assert times.expected(cell_key("gaze", {"gaze_model": "agil"})) == 150
    assert times.expected(cell_key("gaze", {"gaze_model": "new"})) == 300  # the study's mean
    assert times.expected(cell_key("main", {"imitation": "bc"})) is None
    keys = [cell_key("gaze", {"gaze_model": "tgaze"}), cell_key("main", {"imitation": "bc"})]
    assert times.remaining(keys) == (600, 1, 1)


def _plan(tiny_cfg, run_dir: Path):
    cfg = tiny_cfg(["ablation=tagil", "ablation.seeds=2"], sub="ab", config_name="ablate")
    ablate.validate(cfg)
    plan = ablate._all_jobs(cfg, run_dir)
    gaze, main = plan[0][2], plan[1][2]
    assert [(j.cell["gaze_model"], j.seed) for j in gaze][:3] == [
        ("agil", 0),
        ("agil", 1),
        ("tgaze", 0),
    ]
    assert [j.cell["imitation"] for j in main][::2] == ["bc", "agil", "tagil"]
    return cfg, plan, gaze, main


def _reckon(cfg, plan, machine, capsys):
    done = [
        (ablate._key(j), j.dir)
        for _, _, jobs in plan
        for j in jobs
        if ablate._finished(j.dir, False)
    ]
    pending = [j for _, _, jobs in plan for j in jobs if not ablate._finished(j.dir, False)]
    times = from_runs(done, machine)
    est = ablate._estimate(cfg, plan, pending, None, 2, 1, times)  # no train-ppo: nothing composed
    return est, capsys.readouterr().out, pending, times


def test_a_resumed_tagil_ablation_is_estimated_from_its_finished_runs(
    tiny_cfg, tmp_path, machine, capsys
):
    cfg, plan, gaze, main = _plan(tiny_cfg, tmp_path / "ab")
    est, out, _, _ = _reckon(cfg, plan, machine, capsys)
    assert est is None and "no finished run of their study on this machine" in out  # a fresh one

    _finish(gaze[0].dir, machine, wall_s=100.0)  # agil, seed 0
    _finish(gaze[2].dir, machine, wall_s=300.0)  # tgaze, seed 0
    _finish(
        gaze[1].dir, {**machine, "cores": 999}, wall_s=9999.0
    )  # finished elsewhere: not a guide
    est, out, pending, _ = _reckon(cfg, plan, machine, capsys)
    assert [j.index for j in pending] == [3, *(j.index for j in main)]
    assert est["wall_s"] == pytest.approx(
        300.0 / 2
    )  # tgaze seed 1 at its cell's 300 s, 2 at a time
    assert est["runs_not_counted"] == {"train-tagil": 6}
    assert est["from_finished_runs"] == {
        "runs": 1,
        "seconds_per_run": {"gaze gaze_model=tgaze": 300.0},
    }
    assert "estimated wall time 0:02:30" in out and "gaze gaze_model=tgaze 0:05:00" in out
    assert "6 train-tagil runs not counted" in out

    _finish(main[0].dir, machine, wall_s=500.0, session_wall_s=600.0)  # bc, seed 0
    est, out, _, _ = _reckon(cfg, plan, machine, capsys)
    # tgaze 300 s; bc seed 1 at its cell's 600 s; agil and tagil at their study's 600 s
    assert est["wall_s"] == pytest.approx((300.0 + 5 * 600.0) / 2)
    assert est["runs_not_counted"] == {} and "not counted" not in out
    assert "6 train-gaze/train-tagil runs at the mean time" in out


def test_the_time_left_after_a_run_counts_each_cell_at_its_own_pace(
    tiny_cfg, tmp_path, machine, capsys, caplog
):
    cfg, plan, gaze, main = _plan(tiny_cfg, tmp_path / "ab")
    _finish(gaze[0].dir, machine, wall_s=100.0)
    _, _, pending, times = _reckon(cfg, plan, machine, capsys)
    progress = ablate._Progress(pending, 2, 0.0, times)
    with caplog.at_level(logging.INFO, logger=ablate.log.name):
        progress.finished(gaze[2].index, 300.0)  # tgaze seed 0: gaze 100 (agil), 300 (tgaze)
    line = caplog.records[-1].getMessage()
    # left: agil seed 1 at 100 s, tgaze seed 1 at 300 s (both cells timed); 6 policy runs untimed
    assert "(1 of 9)" in line and "about 0:03:20 left and 6 runs of studies not yet timed" in line
    with caplog.at_level(logging.INFO, logger=ablate.log.name):
        progress.finished(main[0].index, 1000.0)
    line = caplog.records[-1].getMessage()
    assert "(2 of 9)" in line and "about 0:45:00 left" in line and "not yet timed" not in line
