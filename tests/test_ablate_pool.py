"""Pooling ablate dirs (`gazebench report dir=A pool=[B]`): B may run a subset of A's cells at
other seeds (more seeds where a claim needs them), never a cell A lacks; and
scripts/fusion_claims.py, which pools any fusion_complexity-style dirs for the seed's claims.
Fast: the ablate dirs are written here as an ablation leaves them (its stored config, each
run's job record and summary), without training anything."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import yaml
from conftest import load_script

from gazebench.algos import stats
from gazebench.runtime.errors import ConfigError
from gazebench.tasks import ablate

GRID = {"fusion": ["none", "weighted"], "reward.gaze_scale": [0.0, 0.05]}


def _ablate_dir(
    root: Path, grid: dict, seeds: list[int], success, base: tuple[str, ...] = ("gaze=learned",)
) -> Path:
    """An ablate dir of `grid` whose run of each cell and seed finished with success(cell, seed)."""
    (root / ".hydra").mkdir(parents=True)
    ablation = {
        "name": "fusion_complexity",
        "command": "train-ppo",
        "kind": "grid",
        "base": list(base),
        "grid": grid,
        "seeds": len(seeds),
        "eval_episodes": 0,
        "metrics": {"success_rate": "eval/success_rate"},
        "compare": [{"factor": "fusion", "a": "weighted", "b": "none"}],
    }
    config = {"task_name": "ablate", "seed": seeds[0], "overrides": [], "ablation": ablation}
    (root / ".hydra" / "config.yaml").write_text(yaml.safe_dump(config))
    k = 0
    for cell in ablate.cells(ablate.OmegaConf.create(ablation)):
        for seed in seeds:
            run = root / str(k)
            run.mkdir()
            record = {"job": k, "study": "main", "cell": cell, "seed": seed}
            (run / ablate.JOB_FILE).write_text(json.dumps(record))
            metrics = {"train/success_rate": success(cell, seed)}
            (run / "summary.json").write_text(json.dumps({"metrics": metrics}))
            k += 1
    return root


def _success(cell: dict, seed: int) -> float:
    return (
        0.1 * seed
        + (0.5 if cell["fusion"] == "weighted" else 0.2)
        + cell.get("reward.gaze_scale", 0.0)
    )


def test_a_pooled_subset_grid_adds_seeds_to_its_cells_only(tmp_path):
    full = _ablate_dir(tmp_path / "full", GRID, [0, 1, 2], _success)
    sub = {"fusion": ["none", "weighted"], "reward.gaze_scale": [0.05]}
    more = _ablate_dir(tmp_path / "more", sub, [3, 4, 5], _success)
    stored = more / ".hydra" / "config.yaml"  # another analysis (compare:) changes no run: pools
    config = yaml.safe_load(stored.read_text())
    config["ablation"]["compare"] = []
    stored.write_text(yaml.safe_dump(config))
    ablate.check_pool(full, [more])
    out = tmp_path / "out"
    out.mkdir()
    ((name, result),) = ablate.summarise_dir(full, out, pool=[more])
    assert name == "main" and result["runs"] == 12 + 6
    with (out / "ablation.csv").open() as f:
        table = {(t["fusion"], t["reward.gaze_scale"]): t for t in csv.DictReader(f)}
    for fusion in ("none", "weighted"):
        for scale, seeds in (("0.0", [0, 1, 2]), ("0.05", [0, 1, 2, 3, 4, 5])):
            t = table[(fusion, scale)]
            expected = sum(
                _success({"fusion": fusion, "reward.gaze_scale": float(scale)}, s) for s in seeds
            )
            assert int(t["n"]) == len(seeds)
            assert float(t["success_rate_mean"]) == pytest.approx(expected / len(seeds), abs=5e-4)
    assert (
        "3-6 seeds pooled from 2 ablate dirs" in (out / "ablation.md").read_text().splitlines()[0]
    )


def test_a_pooled_dir_with_a_cell_the_first_lacks_is_refused(tmp_path):
    small = {"fusion": ["none", "weighted"], "reward.gaze_scale": [0.05]}
    first = _ablate_dir(tmp_path / "small", small, [0, 1], _success)
    full = _ablate_dir(tmp_path / "full", GRID, [2, 3], _success)
    with pytest.raises(ConfigError, match=r"reward.gaze_scale=0.0, a value dir=.*lacks \(0.05\)"):
        ablate.check_pool(first, [full])
    other = _ablate_dir(
        tmp_path / "other", {"fusion": ["none"], "env.fov_deg": [30]}, [4], _success
    )
    with pytest.raises(
        ConfigError, match=r"ran another grid .*its factors \(env.fov_deg, fusion\) differ"
    ):
        ablate.check_pool(full, [other])
    again = _ablate_dir(tmp_path / "again", small, [3], _success)  # seed 3 of a cell full has
    with pytest.raises(ConfigError, match="both ran study main .*seed 3; pooled ablations need"):
        ablate.check_pool(full, [again])


def test_fusion_claims_pools_dirs_and_keeps_the_potential_shaped_reward_apart(tmp_path, capsys):
    claims = load_script("fusion_claims")
    grid = {"env.complexity": ["complex"], **GRID}
    first = _ablate_dir(tmp_path / "a", grid, [0, 1, 2], _success)
    more = _ablate_dir(
        tmp_path / "b", {**grid, "fusion": ["none"], "reward.gaze_scale": [0.0]}, [3], _success
    )
    pot = _ablate_dir(
        tmp_path / "p",
        {**grid, "fusion": ["weighted"], "reward.gaze_scale": [0.05]},
        [0, 1],
        lambda cell, seed: 0.9 + 0.01 * seed,
        base=("gaze=learned", "reward.gaze_shaping=potential"),
    )
    cells = claims.load_cells([first, more, pot])
    assert sorted(cells[("complex", "none", 0.0, "dense")]) == [0, 1, 2, 3]
    assert [
        r["success_rate"] for r in cells[("complex", "weighted", 0.05, "potential")].values()
    ] == [0.9, 0.91]
    assert len(cells[("complex", "weighted", 0.05, "dense")]) == 3
    tests = {(t["a"], t["b"]): t for t in claims.contrasts(cells, 0.05)}
    t = tests[("weighted/0.05, potential", "none/0")]
    none0 = [_success({"fusion": "none", "reward.gaze_scale": 0.0}, s) for s in range(4)]
    assert t["n"] == [2, 4] and t["diff"] == pytest.approx(0.905 - sum(none0) / 4)
    assert ("weighted/0", "none/0") in tests and len(tests) == len(claims.contrasts(cells, 0.05))
    m = len(tests)
    assert all(min(1.0, x["p"] * m) >= x["p_holm"] >= x["p"] for x in tests.values())
    a, b = (
        cells[("complex", "weighted", 0.05, "potential")],
        cells[("complex", "none", 0.0, "dense")],
    )
    groups = [[r["success_rate"] for r in g.values()] for g in (a, b)]
    assert t["seeds_for_80pct_power"] == stats.seeds_for_power(groups, [1, -1])
    baselines = tmp_path / "baselines.json"
    random = {f"complex_random_s{s}": {"success_rate": 0.1 * s} for s in range(6)}
    baselines.write_text(json.dumps({"runs": random}))
    assert claims._baseline(json.loads(baselines.read_text()), "complex", "random", {0, 1, 3}) == (
        pytest.approx(0.4 / 3)
    )
    png, out = tmp_path / "claims.png", tmp_path / "claims.json"
    args = [str(first), str(more), str(pot), "--png", str(png), "--baselines", str(baselines)]
    assert claims.main([*args, "--json", str(out)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # strict JSON: a figure that could not be computed is null, not NaN
    written = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert len(written["tests"]) == m
    assert (
        "| complex | weighted/0.05, potential | 0.905 ± 0.007 | 2 | 0.90, 0.91 |"
        in capsys.readouterr().out
    )
    with pytest.raises(SystemExit, match="seed 1 is also in another dir"):
        claims.load_cells([first, _ablate_dir(tmp_path / "c", grid, [1], _success)])


def test_report_compare_tests_an_interaction_on_runs_made_without_it(tiny_cfg, tmp_path):
    from gazebench.tasks import report

    grid = {"env.complexity": ["simple", "complex"], "fusion": ["none", "weighted"]}

    def success(cell: dict, seed: int) -> float:  # weighted gains 0.3 in complex, 0 in simple
        gain = 0.3 if cell["env.complexity"] == "complex" and cell["fusion"] == "weighted" else 0
        return 0.4 + 0.02 * seed + gain

    root = _ablate_dir(tmp_path / "ab", grid, [0, 1, 2], success)
    interaction = (
        "[{factor: fusion, a: weighted, b: none, by: env.complexity, by_a: complex, by_b: simple}]"
    )
    cfg = tiny_cfg([f"dir={root}", f"compare={interaction}"], sub="rep", config_name="report")
    report.validate(cfg)
    out = Path(report.run(cfg)["html"]).parent
    md = (out / "ablation.md").read_text()
    assert "Interaction, success_rate: (fusion=weighted − none at env.complexity=complex)" in md
    assert "difference 0.300" in md and "Welch t-test" not in md  # the preset's compare replaced
    with (out / "ablation_tests.csv").open() as f:
        (test,) = list(csv.DictReader(f))
    assert float(test["diff"]) == pytest.approx(0.3) and test["by"] == "env.complexity"
    bad = "[{factor: fusion, a: weighted, b: none, by: fusion, by_a: none, by_b: weighted}]"
    cfg = tiny_cfg([f"dir={root}", f"compare={bad}"], sub="bad", config_name="report")
    with pytest.raises(ConfigError, match=r"^compare: by='fusion' must be another factor"):
        report.validate(cfg)
