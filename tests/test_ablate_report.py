"""A real tiny ablation through the CLI, killed after its first run and resumed with more
jobs than runs; then its tables, curves, estimate and `gazebench report` page (in headless
Chromium when it is installed: `make setup-browser`)."""

from __future__ import annotations

import csv
import html
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gazebench import cli
from gazebench.tasks import ablate

ROOT = Path(__file__).resolve().parent.parent
# 2 cells (fov 30 and 90) x 2 seeds, 2 eval episodes each, at debug=tiny's 32 px
ARGS = [
    "ablate",
    "ablation=fov",
    "debug=tiny",
    "ablation.grid={env.fov_deg:[30,90],backbone:[nature_cnn]}",
    "ablation.seeds=2",
    "ablation.eval_episodes=2",
    "ablation.compare=[{factor: env.fov_deg, a: 90, b: 30}]",
]
TIMEOUT_S = 1800  # minutes on a quiet machine; far more on a loaded one


def _env(runs: Path) -> dict[str, str]:
    return {
        **os.environ,
        "PYTHONPATH": str(ROOT),
        "GAZEBENCH_RUNS_DIR": str(runs),
        "MUJOCO_GL": "egl",
        "HYDRA_FULL_ERROR": "1",
    }


def _mtimes(run_dir: Path) -> dict[int, int]:
    """mtime of summary.json of each run that finished (training and eval)."""
    out = {}
    for d in run_dir.iterdir():
        if d.name.isdigit() and (d / "eval" / "summary.json").is_file():
            out[int(d.name)] = (d / "summary.json").stat().st_mtime_ns
    return out


@pytest.fixture(scope="module")
def resumed(tmp_path_factory):
    """Start the ablation with 1 job, SIGKILL it once runs 0 and 1 have finished, resume with
    5 jobs (2 runs left: 2 processes)."""
    tmp = tmp_path_factory.mktemp("ablate")
    runs = tmp / "runs"
    first_log = tmp / "first.log"
    with first_log.open("w") as out:
        proc = subprocess.Popen(
            [sys.executable, "-m", "gazebench.cli", *ARGS, "ablate.jobs=1"],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=_env(runs),
            cwd=tmp,
        )
        deadline = time.monotonic() + TIMEOUT_S
        run_dir = None
        while time.monotonic() < deadline and proc.poll() is None:
            found = list(runs.glob("ablate/*/1/eval/summary.json"))
            if found:
                run_dir = found[0].parent.parent.parent
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
    assert run_dir is not None, first_log.read_text()[-3000:]
    assert proc.returncode == -signal.SIGKILL, "the ablation finished before it was killed"
    before = _mtimes(run_dir)
    assert {0, 1} <= set(before) and len(before) < 4
    assert not (run_dir / "summary.json").exists()
    second = subprocess.run(
        [sys.executable, "-m", "gazebench.cli", "ablate", f"resume={run_dir}", "ablate.jobs=5"],
        capture_output=True,
        text=True,
        env=_env(runs),
        cwd=tmp,
        timeout=TIMEOUT_S,
    )
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    return {
        "run_dir": run_dir,
        "runs": runs,
        "before": before,
        "first": first_log.read_text(),
        "second": second.stdout + second.stderr,
    }


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_resume_skips_finished_runs_and_counts_each_run_once(resumed):
    run_dir = resumed["run_dir"]
    with (run_dir / "runs.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert {(r["env.fov_deg"], r["seed"]) for r in rows} == {
        (fov, seed) for fov in ("30", "90") for seed in ("0", "1")
    }
    assert sorted(int(r["job"]) for r in rows) == [0, 1, 2, 3]
    after = _mtimes(run_dir)
    for job, mtime in resumed["before"].items():
        assert after[job] == mtime, f"finished run {job} was run again"
    assert sorted(after) == [0, 1, 2, 3]
    done = len(resumed["before"])
    assert f"{done} of 4 runs finished, {4 - done} to run" in resumed["second"]
    # a run the kill interrupted was moved aside, never counted; runs not yet started had no dir
    unfinished = run_dir / ".unfinished"
    asides = list(unfinished.iterdir()) if unfinished.exists() else []
    assert len(asides) <= 1 and not any((a / "summary.json").exists() for a in asides)
    assert "ablate.jobs=5" not in (run_dir / ".hydra" / "overrides.yaml").read_text()
    assert "ablate.jobs=5" in (run_dir / ".hydra_resume" / "overrides.yaml").read_text()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["resumed"] is True and summary["runs_this_session"] == 4 - done
    assert len(summary["sessions"]) == 2


def test_more_jobs_than_runs_is_a_warning_and_the_grid_runs(resumed):
    assert "ablate.jobs=5 is more than the 4 runs" in resumed["second"]
    summary = json.loads((resumed["run_dir"] / "summary.json").read_text())
    assert summary["jobs"] == 4 - len(resumed["before"])  # one process per remaining run
    assert summary["threads_per_job"] == max(1, (os.cpu_count() or 1) // summary["jobs"])


def test_ablate_threads_caps_every_run_and_null_splits_the_cores():
    assert ablate.threads_per_job(None, 2, cores=8) == 4
    assert ablate.threads_per_job(None, 4, cores=2) == 1
    assert ablate.threads_per_job(1, 1, cores=8) == 1  # one core left free for other work
    assert ablate._threads(None, ablate.threads_per_job(1, 1, cores=8)) == 1
    assert ablate._threads(4, ablate.threads_per_job(2, 1, cores=8)) == 2


def test_estimate_is_printed_before_the_first_run_and_the_wall_time_at_the_end(resumed):
    first = resumed["first"]
    assert "estimated wall time" in first
    assert first.index("estimated wall time") < first.index("run 0, seed 0")
    assert "wall time" in resumed["second"].split("estimated wall time")[-1]
    summary = json.loads((resumed["run_dir"] / "summary.json").read_text())
    assert summary["wall_s"] > 0 and summary["estimated_wall_s"] > 0
    est = summary["estimate"]
    assert est["train_fps"] > 0 and est["collect_fps"] > 0 and est["train_frames"] > 0
    start = json.loads((resumed["run_dir"] / "ablate.json").read_text())
    assert start["sessions"][0]["estimate"]["wall_s"] > 0  # the killed session's estimate


def test_tables_have_mean_std_ci_iqm_and_holm_corrected_comparisons(resumed):
    run_dir = resumed["run_dir"]
    md = (run_dir / "ablation.md").read_text()
    for needle in ("mean ± std", "95% CI", "IQM", "Welch t-test", "Holm p", "env.fov_deg=90 vs 30"):
        assert needle in md, needle
    with (run_dir / "ablation.csv").open() as f:
        table = list(csv.DictReader(f))
    assert len(table) == 2
    for t in table:
        assert t["n"] == "2" and t["episodes"] == "2"  # IQM over 2 seeds x 2 episodes
        assert float(t["episode_length_ci_lo"]) <= float(t["episode_length_mean"])
        assert float(t["episode_length_mean"]) <= float(t["episode_length_ci_hi"])
        assert t["success_rate_iqm"] != ""
    summary = json.loads((run_dir / "summary.json").read_text())
    tests = summary["studies"]["main"]["tests"]
    assert len(tests) == 1 and tests[0]["n_a"] == 2 and tests[0]["n_b"] == 2


def test_learning_curves_one_png_per_metric(resumed):
    run_dir = resumed["run_dir"]
    for metric in ("train_success_rate", "train_spl", "train_episode_length"):
        png = run_dir / f"ablation_curve_{metric}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
    assert (run_dir / "ablation.png").read_bytes()[:4] == b"\x89PNG"


def _report(resumed, tiny_cfg) -> Path:
    from gazebench.tasks import report

    cfg = tiny_cfg([f"dir={resumed['run_dir']}"], sub="report", config_name="report")
    report.validate(cfg)
    out = report.run(cfg)
    assert out["studies"] == 1
    return Path(out["html"])


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_report_html_has_tables_figures_and_provenance(resumed, tiny_cfg):
    from gazebench.runtime.machine import cpu_model

    page = _report(resumed, tiny_cfg).read_text()
    summary = json.loads((resumed["run_dir"] / "summary.json").read_text())
    assert summary["command_line"].startswith("gazebench ablate ")
    assert html.escape(summary["command_line"]) in page
    assert summary["git_commit"] and summary["git_commit"] in page
    assert cpu_model() in page and "IQM" in page and "Holm p" in page
    assert page.count('<img src="data:image/png;base64,') >= 5  # bars, 3 curves, all runs
    assert "http://" not in page and "https://" not in page and "<script" not in page


def _chromium() -> tuple[str, str] | None:
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    return (browser, driver) if browser and driver else None


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
@pytest.mark.skipif(_chromium() is None, reason="chromium/chromedriver absent: make setup-browser")
def test_report_html_renders_in_headless_chromium(resumed, tiny_cfg, tmp_path):
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.service import Service

    page = _report(resumed, tiny_cfg)
    browser, driver_path = _chromium()
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in (
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--window-size=1400,1000",
        f"--user-data-dir={tmp_path / 'chromium-profile'}",
    ):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(executable_path=driver_path), options=options)
    try:
        driver.set_page_load_timeout(120)
        driver.get(page.as_uri())
        assert driver.execute_script("return document.readyState") == "complete"
        assert "gazebench report" in driver.title
        images = driver.execute_script(
            "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])"
        )
        assert len(images) >= 5
        assert all(complete and width > 0 for _, complete, width in images), images
        tables = driver.execute_script("return document.querySelectorAll('table').length")
        assert tables >= 2
        severe = [e for e in driver.get_log("browser") if e["level"] == "SEVERE"]
        assert not severe, severe
        shot = tmp_path / "report.png"
        height = driver.execute_script("return document.body.scrollHeight")
        driver.set_window_size(1400, min(int(height) + 100, 8000))
        assert driver.save_screenshot(str(shot))
    finally:
        driver.quit()
    assert shot.read_bytes()[:4] == b"\x89PNG"
    artifacts = Path(os.environ.get("GAZEBENCH_TEST_ARTIFACTS", ROOT / "runs" / "test-artifacts"))
    artifacts.mkdir(parents=True, exist_ok=True)
    shutil.copy(shot, artifacts / "report_screenshot.png")


# -- bad input: exit 2, one line, no run dir -------------------------------------------------------
def _run_dirs(root: Path) -> list[Path]:
    return [p for p in root.rglob(".hydra")] if root.exists() else []


def test_zero_jobs_exits_2(runs_dir, capsys, restore_argv):
    assert cli.main([*ARGS, "ablate.jobs=0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "ablate.jobs=0: must be an integer >= 1" in err
    assert not _run_dirs(runs_dir)


def test_bad_run_order_exits_2(runs_dir, capsys, restore_argv):
    assert cli.main([*ARGS, "ablate.order=random"]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        len(err.splitlines()) == 1 and "ablate.order='random': must be one of cells, seeds" in err
    )
    assert not _run_dirs(runs_dir)


def test_run_order_seeds_starts_whole_seeds_and_keeps_the_numbers():
    jobs = [
        ablate.Job(k, "main", {"fov": fov}, seed, [], Path(str(k)))
        for k, (fov, seed) in enumerate((f, s) for f in (30, 60, 90) for s in (0, 1))
    ]
    assert ablate.run_order(jobs, "cells") == jobs
    seeds = ablate.run_order(jobs, "seeds")
    assert [(j.seed, j.cell["fov"]) for j in seeds] == [
        (0, 30), (0, 60), (0, 90), (1, 30), (1, 60), (1, 90)
    ]  # fmt: skip
    assert [j.index for j in seeds] == [0, 2, 4, 1, 3, 5]  # each run keeps its number and dir
    assert sorted(j.index for j in seeds) == [j.index for j in jobs]


def test_resume_of_another_presets_dir_exits_2(resumed, runs_dir, capsys, restore_argv):
    run_dir = resumed["run_dir"]
    record = (run_dir / ".hydra_resume" / "overrides.yaml").read_text()
    assert cli.main(["ablate", "ablation=complexity", f"resume={run_dir}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "ablation=fov, not ablation=complexity" in err and str(run_dir) in err
    assert not _run_dirs(runs_dir)
    assert (run_dir / ".hydra_resume" / "overrides.yaml").read_text() == record  # untouched
    # a run dir of another command is not an ablate dir either
    assert cli.main(["ablate", f"resume={run_dir / '0'}"]) == 2
    assert "a train-ppo run dir, not an ablate run dir" in capsys.readouterr().err


def test_report_of_a_dir_without_finished_runs_exits_2(runs_dir, tmp_path, capsys, restore_argv):
    unfinished = tmp_path / "ablate" / "x" / "0"
    (unfinished / ".hydra").mkdir(parents=True)
    (unfinished / "metrics.jsonl").write_text("")
    assert cli.main(["report", str(tmp_path / "ablate")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds no finished run" in err
    assert not _run_dirs(runs_dir)


@pytest.fixture(scope="module")
def second_seeds(resumed):
    """The same grid again at seed 2 (one seed a cell): an ablation grown by a second one."""
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gazebench.cli",
            *[a for a in ARGS if not a.startswith("ablation.seeds=")],
            "ablation.seeds=1",
            "seed=2",
            "ablate.jobs=2",
            "name=seed2",
        ],
        capture_output=True,
        text=True,
        env=_env(resumed["runs"]),
        cwd=resumed["run_dir"].parent.parent.parent,
        timeout=TIMEOUT_S,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (found,) = resumed["runs"].glob("ablate/*_seed2")
    return found


def _eval_success(job_dir: Path) -> float:
    return json.loads((job_dir / "eval" / "summary.json").read_text())["metrics"][
        "eval/success_rate"
    ]


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_report_pools_an_ablation_run_again_at_other_seeds(resumed, second_seeds, tiny_cfg):
    from gazebench.tasks import report

    first = resumed["run_dir"]
    cfg = tiny_cfg([f"dir={first}", f"pool=[{second_seeds}]"], sub="pooled", config_name="report")
    report.validate(cfg)
    out = Path(report.run(cfg)["html"]).parent
    md = (out / "ablation.md").read_text()
    assert "3 seeds pooled from 2 ablate dirs" in md.splitlines()[0]
    with (out / "ablation.csv").open() as f:
        table = {t["env.fov_deg"]: t for t in csv.DictReader(f)}
    for fov in ("30", "90"):  # each cell: the mean of its 3 runs' own eval summaries
        runs = [
            d
            for base in (first, second_seeds)
            for d in base.iterdir()
            if d.name.isdigit()
            and json.loads((d / ablate.JOB_FILE).read_text())["cell"]["env.fov_deg"] == int(fov)
        ]
        seeds = sorted(json.loads((d / ablate.JOB_FILE).read_text())["seed"] for d in runs)
        assert seeds == [0, 1, 2]
        expected = sum(_eval_success(d) for d in runs) / 3
        assert float(table[fov]["success_rate_mean"]) == pytest.approx(expected, abs=5e-4)
        assert table[fov]["n"] == "3" and table[fov]["episodes"] == "2"
    page = (out / "report.html").read_text()
    for d in (first, second_seeds):
        summary = json.loads((d / "summary.json").read_text())
        assert html.escape(summary["command_line"]) in page
    pooled = json.loads((out / "summary.json").read_text())["pooled"]
    assert [p["dir"] for p in pooled] == [str(second_seeds)] and pooled[0]["git_commit"]


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_pooling_a_repeated_seed_or_another_grid_exits_2(
    resumed, second_seeds, tmp_path, runs_dir, capsys, restore_argv
):
    first = resumed["run_dir"]
    assert cli.main(["report", str(second_seeds), f"pool=[{first},{second_seeds}]"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "need disjoint seeds" in err and "seed 2" in err
    other = tmp_path / "other"
    shutil.copytree(second_seeds, other)
    stored = other / ".hydra" / "config.yaml"
    stored.write_text(stored.read_text().replace("eval_episodes: 2", "eval_episodes: 3"))
    assert cli.main(["report", str(first), f"pool=[{other}]"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"pool: {other} ran another grid" in err
    assert cli.main(["report", str(first), f"pool=[{tmp_path / 'absent'}]"]) == 2
    assert "absent: no such directory" in capsys.readouterr().err
    assert not _run_dirs(runs_dir)
