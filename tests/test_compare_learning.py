"""scripts/compare_learning.py: learning curves of two configs, compared with statistics."""

import json

import numpy as np
import pytest
from conftest import load_script
from scipy import stats


def _results(tmp_path, name, curve, **changes):
    seeds = sorted({int(s) for by_seed in curve.values() for s in by_seed})
    data = {
        "seeds": seeds,
        "frames": 1000,
        "episodes": 50,
        "eval_seed": 0,
        "overrides": [f"x={name}"],
        "curve": {str(f): {str(s): v for s, v in by.items()} for f, by in curve.items()},
        "final": {
            str(s): {"eval_random/success_rate": 0.2, "eval_oracle/success_rate": 1.0}
            for s in seeds
        },
        "commit": "abc1234",
        "machine": "cpu X",
    }
    data.update(changes)
    path = tmp_path / f"{name}.json"
    path.write_text(json.dumps(data))
    return path


def test_differences_and_p_values_match_scipy(tmp_path):
    mod = load_script("compare_learning")
    a = _results(tmp_path, "a", {500: {0: 0.2, 1: 0.3, 2: 0.1}, 1000: {0: 0.4, 1: 0.5, 2: 0.3}})
    # b also scored 750 frames, which a did not: only the shared checkpoints are compared
    b = _results(
        tmp_path,
        "b",
        {
            500: {0: 0.3, 1: 0.5, 2: 0.2},
            750: {0: 0.1, 1: 0.1, 2: 0.1},
            1000: {0: 0.6, 1: 0.8, 2: 0.5},
        },
    )
    out = tmp_path / "out"
    assert mod.main(["--run", f"const={a}", "--run", f"linear={b}", "--out", str(out)]) == 0
    res = json.loads((out / "compare.json").read_text())
    assert res["frames"] == [500, 1000]
    c = res["contrasts"]["linear - const"]
    last_a, last_b = [0.4, 0.5, 0.3], [0.6, 0.8, 0.5]
    assert c["last"]["difference"] == pytest.approx(np.mean(last_b) - np.mean(last_a))
    assert c["last"]["welch_p"] == pytest.approx(
        stats.ttest_ind(last_b, last_a, equal_var=False).pvalue
    )
    assert c["last"]["paired_p"] == pytest.approx(stats.ttest_rel(last_b, last_a).pvalue)
    lo, hi = c["last"]["ci95"]
    assert lo <= c["last"]["difference"] <= hi
    auc_a = [np.mean([0.2, 0.4]), np.mean([0.3, 0.5]), np.mean([0.1, 0.3])]
    auc_b = [np.mean([0.3, 0.6]), np.mean([0.5, 0.8]), np.mean([0.2, 0.5])]
    m = c["mean_over_checkpoints"]
    assert m["difference"] == pytest.approx(np.mean(auc_b) - np.mean(auc_a))
    assert m["welch_p"] == pytest.approx(stats.ttest_ind(auc_b, auc_a, equal_var=False).pvalue)
    lab = res["runs"]["linear"]
    assert lab["mean_ci"][1][0] == pytest.approx(np.mean(last_b))
    assert lab["random"] == pytest.approx(0.2) and lab["oracle"] == pytest.approx(1.0)
    md = (out / "compare.md").read_text()
    assert "| 1,000 | 0.400" in md and "linear - const" in md
    assert (out / "compare.png").stat().st_size > 0


@pytest.mark.parametrize(
    "change, message",
    [
        ({"frames": 2000}, "frames=2000 but const has 1000"),
        ({"episodes": 20}, "episodes=20 but const has 50"),
    ],
)
def test_runs_on_other_work_are_refused(tmp_path, capsys, change, message):
    mod = load_script("compare_learning")
    a = _results(tmp_path, "a", {1000: {0: 0.4, 1: 0.5}})
    b = _results(tmp_path, "b", {1000: {0: 0.6, 1: 0.7}}, **change)
    out = tmp_path / "out"
    assert mod.main(["--run", f"const={a}", "--run", f"linear={b}", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not out.exists()


def test_bad_run_arguments_get_one_line(tmp_path, capsys):
    mod = load_script("compare_learning")
    a = _results(tmp_path, "a", {1000: {0: 0.4}})
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    cases = [
        (["--run", f"{a}"], "expected LABEL=PATH"),
        (["--run", f"a={a}"], "at least two"),
        (["--run", f"a={a}", "--run", f"a={a}"], "given twice"),
        (["--run", f"a={a}", "--run", f"b={tmp_path / 'none.json'}"], "no such file"),
        (["--run", f"a={a}", "--run", f"b={bad}"], "not JSON"),
    ]
    for argv, message in cases:
        assert mod.main([*argv, "--out", str(tmp_path / "out")]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, (argv, err)


def test_small_p_values_are_not_printed_as_zero():
    fmt_p = load_script("compare_learning").fmt_p
    assert fmt_p(0.0468) == "0.047"
    assert fmt_p(0.00018) == "1.8e-04"
    assert fmt_p(float("nan")) == "nan"
