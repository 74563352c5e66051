"""The ablation tables' statistics: bootstrap CIs, IQM over seeds × episodes, Welch + Holm."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from scipy import stats as sps

from gazebench.algos import stats
from gazebench.algos.evaluation import EvalResult
from gazebench.envs.measures import EPISODE_KEYS
from gazebench.runtime.errors import ConfigError
from gazebench.tasks import ablate


def test_holm_adjusts_like_the_step_down_procedure():
    # m = 4 finite p-values: sorted 0.01, 0.02, 0.03, 0.2 -> 0.04, 0.06, 0.06 (monotone), 0.2
    adjusted = stats.holm([0.03, 0.01, 0.2, math.nan, 0.02])
    assert adjusted[1] == pytest.approx(0.04)
    assert adjusted[4] == pytest.approx(0.06)
    assert adjusted[0] == pytest.approx(0.06)
    assert adjusted[2] == pytest.approx(0.2)
    assert math.isnan(adjusted[3])
    assert stats.holm([0.5, 0.6]) == [1.0, 1.0]  # capped at 1


def test_t_interval_is_students():
    m, lo, hi = stats.t_interval([0.2, 0.4, 0.9])
    half = sps.t.ppf(0.975, 2) * np.std([0.2, 0.4, 0.9], ddof=1) / math.sqrt(3)
    assert m == pytest.approx(0.5) and (lo, hi) == pytest.approx((0.5 - half, 0.5 + half))
    one = stats.t_interval([0.3])
    assert one[0] == 0.3 and math.isnan(one[1]) and math.isnan(one[2])


def test_iqm_is_over_all_seeds_and_episodes_and_the_ci_covers_it():
    rng = np.random.default_rng(0)
    scores = rng.random((4, 10))
    scores[0, 0] = 50.0  # one outlier episode moves the mean, hardly the IQM
    est = stats.interval_estimates(scores, reps=500)
    assert est["iqm"] == pytest.approx(sps.trim_mean(scores.ravel(), 0.25))
    assert est["mean"] == pytest.approx(scores.mean())
    assert est["mean"] - est["iqm"] > 1.0
    assert est["mean_lo"] <= est["mean"] <= est["mean_hi"]
    assert est["iqm_lo"] <= est["iqm"] <= est["iqm_hi"]
    assert stats.interval_estimates(scores, reps=500) == est  # seeded: reproducible


def test_one_seed_has_no_ci():
    est = stats.interval_estimates(np.array([[0.0, 1.0, 1.0]]), reps=100)
    assert est["mean"] == pytest.approx(2 / 3) and math.isnan(est["mean_lo"])


def test_score_matrix_drops_bad_runs_and_levels_ragged_ones():
    assert stats.score_matrix([[1, 2], [3, math.nan], [5, 6]]).tolist() == [[1, 2], [5, 6]]
    assert stats.score_matrix([[1, 2], [3]]).tolist() == [[1.5], [3.0]]


def test_difference_ci_separates_distinct_groups():
    diff, lo, hi = stats.difference_ci([0.9, 1.0, 1.1, 1.0], [0.0, 0.1, -0.1, 0.05], reps=500)
    assert diff == pytest.approx(1.0 - 0.0125) and 0 < lo < diff < hi
    diff, lo, hi = stats.difference_ci([0.1, 0.5, 0.9], [0.2, 0.5, 0.8], reps=500)
    assert lo < 0 < hi
    assert stats.difference_ci([1, 1], [0, 0]) == (1.0, 1.0, 1.0)
    assert math.isnan(stats.difference_ci([1.0], [0.0, 1.0])[1])


def test_bootstrap_band_skips_missing_steps():
    curves = np.array([[0.0, 1.0, math.nan], [2.0, 3.0, math.nan], [4.0, 5.0, 7.0]])
    mean, lo, hi = stats.bootstrap_band(curves, reps=400)
    assert mean.tolist() == [2.0, 3.0, 7.0]
    assert lo[0] < 2.0 < hi[0] and lo[1] < 3.0 < hi[1]
    assert math.isnan(lo[2]) and math.isnan(hi[2])  # one run only at that step


def test_episode_fields_are_the_ones_eval_averages():
    rng = np.random.default_rng(1)
    keys = (*EPISODE_KEYS, "gaze_iou", "blindness")
    eps = [{"episode": float(i), **{k: float(rng.random()) for k in keys}} for i in range(7)]
    summary = EvalResult(eps).summary()
    for metric, fld in ablate.EPISODE_FIELDS.items():
        assert summary[metric] == pytest.approx(np.mean([e[fld] for e in eps])), metric


def _rows(values: dict[str, list[float]]) -> list[dict]:
    rows, job = [], 0
    for fusion, vs in values.items():
        for seed, v in enumerate(vs):
            rows.append(
                {"job": job, "seed": seed, "fusion": fusion, "acc": v, "run_dir": f"r{job}"}
            )
            job += 1
    return rows


def test_aggregate_uses_each_runs_episodes_for_the_iqm():
    rows = _rows({"none": [0.5, 0.5], "weighted": [0.2, 0.6]})
    episodes = {"r0": {"acc": [0, 1, 0, 1]}, "r1": {"acc": [1, 0, 1, 0]}}  # 'none' has episodes
    table = ablate.aggregate(rows, ["fusion"], ["acc"], episodes=episodes, reps=300)
    none, weighted = table
    assert (none["episodes"], weighted["episodes"]) == (4, 1)
    assert none["acc_mean"] == pytest.approx(0.5) and none["acc_std"] == pytest.approx(0.0)
    assert none["acc_iqm"] == pytest.approx(sps.trim_mean([0, 1, 0, 1, 1, 0, 1, 0], 0.25))
    assert weighted["acc_std"] == pytest.approx(np.std([0.2, 0.6], ddof=1))
    assert weighted["acc_ci_lo"] == pytest.approx(0.2) and weighted["acc_ci_hi"] == pytest.approx(
        0.6
    )


def test_comparisons_run_welch_and_holm_over_the_table():
    rows = _rows(
        {"none": [0.1, 0.2, 0.15], "weighted": [0.8, 0.9, 0.85], "channel": [0.1, 0.3, 0.2]}
    )
    specs = [
        {"factor": "fusion", "a": "weighted", "b": "none", "metric": "acc"},
        {"factor": "fusion", "a": "channel", "b": "none", "metric": "acc"},
    ]
    tests = ablate.comparisons(rows, ["fusion"], specs, reps=300)
    assert len(tests) == 2
    t, p = sps.ttest_ind([0.8, 0.9, 0.85], [0.1, 0.2, 0.15], equal_var=False)
    assert tests[0]["t"] == pytest.approx(t) and tests[0]["p"] == pytest.approx(p)
    assert [x["p_holm"] for x in tests] == pytest.approx(stats.holm([x["p"] for x in tests]))
    assert tests[0]["p_holm"] >= tests[0]["p"]
    assert tests[0]["diff_lo"] > 0 and tests[1]["diff_lo"] < tests[1]["diff"]
    line = ablate.comparison_line(tests[0])
    assert "Welch t-test" in line and "Holm p" in line and "weighted vs none" in line
    assert "power" not in line  # significant: no planning figure
    # channel vs none (+0.05, p ~ 0.7) is not: the line says how many seeds would resolve it
    n = stats.seeds_for_power([[0.1, 0.3, 0.2], [0.1, 0.2, 0.15]], [1, -1])
    assert tests[1][ablate._POWER_KEY] == n and 3 < n < 1000
    assert f"80% power at this difference: {int(n)} seeds a group" in ablate.comparison_line(
        tests[1]
    )


def test_an_interaction_compares_a_factors_difference_across_another_factor():
    acc = {  # (fusion, complexity, reward) -> per-seed accuracy
        ("weighted", "complex", 0): [0.7, 0.8, 0.75],
        ("none", "complex", 0): [0.3, 0.4, 0.35],
        ("weighted", "simple", 0): [0.55, 0.6, 0.5],
        ("none", "simple", 0): [0.5, 0.45, 0.55],
        ("weighted", "complex", 1): [0.5, 0.6, 0.4],
        ("none", "complex", 1): [0.5, 0.4, 0.6],
        ("weighted", "simple", 1): [0.5, 0.6, 0.4],
        ("none", "simple", 1): [0.5, 0.4, 0.6],
    }
    rows = [
        {"seed": s, "fusion": f, "env.complexity": c, "reward": r, "acc": v, "run_dir": "x"}
        for (f, c, r), vs in acc.items()
        for s, v in enumerate(vs)
    ]
    spec = {
        "factor": "fusion",
        "a": "weighted",
        "b": "none",
        "by": "env.complexity",
        "by_a": "complex",
        "by_b": "simple",
        "metric": "acc",
    }
    factors = ["fusion", "env.complexity", "reward"]
    plain = {"factor": "fusion", "a": "weighted", "b": "none", "metric": "acc"}
    tests = ablate.comparisons(rows, factors, [spec, plain], reps=300)
    inter = [t for t in tests if "by" in t]
    assert [t["reward"] for t in inter] == [0, 1]  # one per setting of the other factors
    grown, flat = inter
    assert grown["diff"] == pytest.approx((0.75 - 0.35) - (0.55 - 0.5))
    keys = [
        ("weighted", "complex", 0),
        ("none", "complex", 0),
        ("weighted", "simple", 0),
        ("none", "simple", 0),
    ]
    expected = stats.contrast_test([acc[k] for k in keys], [1, -1, -1, 1], reps=300)
    assert (grown["t"], grown["p"]) == pytest.approx(expected[3:])
    assert grown["p"] < 0.05 and grown["diff_lo"] > 0 and flat["diff"] == pytest.approx(0.0)
    assert (grown["n_a"], grown["n_b"], grown["n_a_by_b"], grown["n_b_by_b"]) == (3, 3, 3, 3)
    assert len(tests) == 6  # 2 interactions + 4 plain comparisons (per complexity x reward)
    assert [t["p_holm"] for t in tests] == pytest.approx(stats.holm([t["p"] for t in tests]))
    line = ablate.comparison_line(grown)
    assert line.startswith("Interaction, acc: (fusion=weighted − none at env.complexity=complex)")
    assert "reward=0" in line and "(n = 3, 3 and 3, 3)" in line


def test_a_contrast_of_two_groups_is_welchs_test():
    a, b = [0.5, 0.6, 0.7, 0.55], [0.3, 0.45, 0.35]
    value, lo, hi, t, p = stats.contrast_test([a, b], [1, -1])
    assert (t, p) == pytest.approx(stats.welch_ttest(a, b))
    assert value == pytest.approx(sum(a) / 4 - sum(b) / 3) and lo < value < hi
    assert math.isnan(stats.contrast_test([a, [0.3]], [1, -1])[3])  # a group of one: no test


@pytest.mark.parametrize("diff", [0.05, 0.1, 0.3])
def test_power_of_two_equal_spread_groups_is_statsmodels_ttest_power(diff):
    from statsmodels.stats.power import TTestIndPower  # the peer (a dependency of rliable's arch)

    base = np.array([0.3, 0.45, 0.5, 0.62, 0.41])
    a, b = base + diff, base  # the same spread, means diff apart
    d = diff / base.std(ddof=1)
    peer = TTestIndPower()
    for n in (2, 5, 13, 40):
        assert stats.contrast_power([a, b], [1, -1], n) == pytest.approx(
            peer.power(effect_size=d, nobs1=n, alpha=0.05), abs=1e-9
        )
    needed = stats.seeds_for_power([a, b], [1, -1])
    assert needed == math.ceil(peer.solve_power(effect_size=d, alpha=0.05, power=0.8))


def test_seeds_for_power_gives_the_power_in_simulation():
    # an interaction of four groups with unequal spreads: at the n it returns, contrast_test
    # rejects about 80% of simulated replications drawn with the observed means and spreads
    rng = np.random.default_rng(0)
    groups = [rng.normal(m, s, 6) for m, s in ((0.6, 0.2), (0.45, 0.1), (0.5, 0.15), (0.5, 0.1))]
    weights = [1, -1, -1, 1]
    n = int(stats.seeds_for_power(groups, weights))
    assert (
        stats.contrast_power(groups, weights, n)
        >= 0.8
        > stats.contrast_power(groups, weights, n - 1)
    )
    means = [g.mean() for g in groups]
    sds = [g.std(ddof=1) for g in groups]
    reps = 2000
    hits = sum(
        stats.contrast_test(
            [rng.normal(m, s, n) for m, s in zip(means, sds, strict=True)], weights, reps=1
        )[4]
        < 0.05
        for _ in range(reps)
    )
    assert abs(hits / reps - stats.contrast_power(groups, weights, n)) < 0.035


def test_seeds_for_power_edge_cases():
    assert math.isnan(stats.seeds_for_power([[0.5], [0.1, 0.2]], [1, -1]))  # one seed
    assert math.isnan(stats.seeds_for_power([[0.5, 0.6], [0.5, 0.6]], [1, -1]))  # no difference
    assert stats.seeds_for_power([[0.6, 0.6], [0.1, 0.1]], [1, -1]) == 2  # nothing varies
    tiny = [[0.50, 0.9, 0.1], [0.501, 0.9, 0.1]]
    assert math.isnan(stats.seeds_for_power(tiny, [1, -1], max_n=50))  # more than max_n
    big = [[0.9, 0.91, 0.92], [0.1, 0.11, 0.12]]  # far into scipy's NaN tail of nct
    assert stats.seeds_for_power(big, [1, -1]) == 2
    assert stats.contrast_power(big, [1, -1], 5000) == pytest.approx(1.0)


def test_old_ttest_key_still_counts_as_a_comparison():
    from omegaconf import OmegaConf

    study = OmegaConf.create(
        {
            "metrics": {"accuracy": "eval/accuracy"},
            "ttest": {"factor": "policy", "a": "tagil", "b": "agil", "metric": "accuracy"},
            "compare": [{"factor": "policy", "a": "agil", "b": "bc"}],
        }
    )
    specs = ablate._compare_specs(study)
    assert [(s["a"], s["b"], s["metric"]) for s in specs] == [
        ("agil", "bc", "accuracy"),
        ("tagil", "agil", "accuracy"),
    ]


@pytest.mark.parametrize(
    ("compare", "needle"),
    [
        ("[{factor: fusion, a: 1, b: 2}]", "factor 'fusion' is not in the grid"),
        ("[{factor: env.fov_deg, a: 45, b: 30}]", "env.fov_deg=45 (a) is not one of its values"),
        ("[{factor: env.fov_deg, a: 90, b: 30, metric: iou}]", "metric 'iou' is not one of"),
        (
            "[{factor: env.fov_deg, a: 90, b: 30, by: backbone, by_a: resnet18}]",
            "an interaction needs by, by_a and by_b together (got by, by_a)",
        ),
        (
            "[{factor: env.fov_deg, a: 90, b: 30, by: env.fov_deg, by_a: 30, by_b: 90}]",
            "by='env.fov_deg' must be another factor of the grid: one of backbone",
        ),
        (
            "[{factor: env.fov_deg, a: 90, b: 30, by: backbone, by_a: vit, by_b: resnet18}]",
            "backbone=vit (by_a) is not one of its values nature_cnn, resnet18",
        ),
        (
            "[{factor: env.fov_deg, a: 90, b: 30, by: backbone, by_a: resnet18, by_b: resnet18}]",
            "by_a and by_b must differ",
        ),
    ],
)
def test_a_bad_comparison_names_the_field(tiny_cfg, compare, needle):
    from gazebench.runtime.errors import ConfigError

    cfg = tiny_cfg(
        ["ablation=fov", f"ablation.compare={compare}", "overrides=['debug=tiny']"],
        sub="ab",
        config_name="ablate",
    )
    with pytest.raises(ConfigError, match="ablation.compare") as e:
        ablate.validate(cfg)
    assert needle in str(e.value)


def test_a_comparison_a_narrowed_grid_cannot_run_is_left_out_with_a_warning(tiny_cfg, caplog):
    # fov's grid: env.fov_deg [30, 60, 90] x backbone [nature_cnn, resnet18]; narrowed here to
    # one backbone, so the interaction across backbones has no cells to read
    interaction = (
        "{factor: env.fov_deg, a: 90, b: 30, by: backbone, by_a: resnet18, by_b: nature_cnn}"
    )
    cfg = tiny_cfg(
        [
            "ablation=fov",
            "ablation.grid.backbone=[nature_cnn]",
            f"ablation.compare=[{{factor: env.fov_deg, a: 90, b: 30}},{interaction}]",
            "overrides=['debug=tiny']",
        ],
        sub="ab",
        config_name="ablate",
    )
    with caplog.at_level("WARNING"):
        ablate.validate(cfg)
    (warning,) = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert "env.fov_deg=90 vs 30 by backbone needs backbone=resnet18" in warning
    assert "left out" in warning
    specs = ablate._compare_specs(cfg.ablation)
    assert [s.get("by") for s in specs] == [None]  # the plain comparison still runs


def test_resume_args_bring_back_the_stored_overrides(tmp_path):
    run = tmp_path / "ab"
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text("task_name: ablate\n")
    (run / ".hydra" / "overrides.yaml").write_text(
        "- ablation=fov\n- debug=tiny\n- overrides=['debug=tiny']\n- ablation.seeds=2\n"
    )
    args = ablate.resume_args([f"resume={run}", "ablate.jobs=2"])
    assert args[:4] == [
        "ablation=fov",
        "debug=tiny",
        "overrides=['debug=tiny']",
        "ablation.seeds=2",
    ]
    assert f"hydra.run.dir='{run.resolve()}'" in args and "ablate.jobs=2" in args
    # an override given again replaces the stored one (and validate() then compares them)
    again = ablate.resume_args([f"resume={run}", "ablation=fusion"])
    assert "ablation=fov" not in again and "ablation=fusion" in again
    assert not any(a.startswith("ablation.") for a in again)  # the old preset's settings
    assert ablate.resume_args(["ablation=fov"]) == ["ablation=fov"]


def test_rliable_leaves_a_borrowed_stderr_open():
    """absl (rliable's import) binds the stderr of its import time and closes it on logging
    reconfiguration (Hydra's dictConfig closes every handler) unless it is sys.stderr then. A
    stream borrowed at import time (pytest's capture) must survive that."""
    import contextlib
    import io

    from absl import logging as absl_logging

    from gazebench.algos.stats import interval_estimates

    handler = absl_logging.get_absl_handler()
    with contextlib.redirect_stderr(io.StringIO()) as borrowed:
        handler.python_handler.stream = sys.stderr  # as an import under the redirect binds it
        interval_estimates(np.ones((2, 3)))
    handler.close()  # what logging.config.dictConfig does to every handler
    assert not borrowed.closed


def test_the_ci_is_over_seeds_not_over_episodes():
    """A run's episodes share its seed's luck: two seeds, one all successes and one all
    failures, leave the mean anywhere in [0, 1]. Resampling seeds independently per episode
    (rliable's task columns) would claim about [0.4, 0.6] from 50 episodes."""
    scores = np.vstack([np.ones(50), np.zeros(50)])
    est = stats.interval_estimates(scores, reps=2000)
    assert est["mean"] == pytest.approx(0.5)
    assert est["mean_lo"] == 0.0 and est["mean_hi"] == 1.0
    assert est["iqm_lo"] == 0.0 and est["iqm_hi"] == 1.0
    # equal seeds: no seed variance, a CI of zero width
    same = np.vstack([np.linspace(0, 1, 50)] * 3)
    tight = stats.interval_estimates(same, reps=500)
    assert tight["mean_lo"] == pytest.approx(tight["mean_hi"])


def test_an_ablate_dir_made_under_a_presets_old_name_resumes(tmp_path):
    """ablation=seed000 is now ablation=fusion: a run dir it made resumes under either name,
    while another preset's dir is still refused."""
    from conftest import make_cfg
    from omegaconf import OmegaConf, open_dict

    old = tmp_path / "old_ablate"
    (old / ".hydra").mkdir(parents=True)
    stored = make_cfg("ablate", ["ablation=fusion"], old)
    with open_dict(stored):
        stored.ablation.name = "seed000"  # as the preset was called when this dir was made
    OmegaConf.save(stored, old / ".hydra" / "config.yaml", resolve=False)
    for name in ("fusion", "seed000"):
        ablate._check_resume(
            make_cfg("ablate", [f"ablation={name}", f"resume={old}"], tmp_path / name)
        )
    with pytest.raises(ConfigError, match="ablation=seed000, not ablation=fov"):
        ablate._check_resume(
            make_cfg("ablate", ["ablation=fov", f"resume={old}"], tmp_path / "fov")
        )
