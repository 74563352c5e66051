"""scripts/learning_results.py --merge: seeds from an earlier results.json join this one's."""

import json
from types import SimpleNamespace

import pytest
from conftest import load_script


def _args(seeds):
    return SimpleNamespace(
        seeds=list(seeds),
        frames=1000,
        episodes=50,
        eval_seed=0,
        overrides=[],
        merged=[],
        train_threads={1: 1},
        train_commits={1: ["def5678"]},
    )


def _earlier(tmp_path, **changes):
    data = {
        "seeds": [0],
        "frames": 1000,
        "episodes": 50,
        "overrides": [],
        "curve": {"500": {"0": 0.25}, "1000": {"0": 0.5}},
        "final": {"0": {"eval/success_rate": 0.5}},
        "commit": "abc1234",
        "machine": "cpu X",
        "train_threads": {"0": 2},
        "train_commits": {"0": ["abc1234"]},
    }
    data.update(changes)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(data))
    return path


def test_merge_adds_the_earlier_seeds_with_their_provenance(tmp_path):
    script = load_script("learning_results")
    args = _args([1])
    curve, final = {500: {1: 0.75}, 1000: {1: 1.0}}, {1: {"eval/success_rate": 1.0}}
    script.merge_results(args, _earlier(tmp_path), curve, final)
    assert curve == {500: {1: 0.75, 0: 0.25}, 1000: {1: 1.0, 0: 0.5}}
    assert sorted(final) == [0, 1] and args.seeds == [0, 1]
    assert args.merged[0]["seeds"] == [0] and args.merged[0]["commit"] == "abc1234"
    assert args.train_threads == {0: 2, 1: 1}
    assert args.train_commits == {0: ["abc1234"], 1: ["def5678"]}


def test_train_commits_follow_a_resumed_chain_and_skip_an_unfinished_run(tmp_path):
    script = load_script("learning_results")
    chain = [tmp_path / n for n in ("a", "b", "c", "d")]
    for d, commit in zip(chain, ("1111111aaa", "1111111aaa", "2222222bbb", None), strict=True):
        d.mkdir()
        if commit:
            (d / "summary.json").write_text(json.dumps({"git_commit": commit}))
    assert script.train_commits(chain) == ["1111111", "2222222"]


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"frames": 2000}, "its frames is 2000"),
        ({"episodes": 20}, "its episodes is 20"),
        ({"eval_seed": 3}, "its eval_seed is 3"),
        ({"overrides": ["fusion=weighted"]}, "its overrides is"),
        ({"seeds": [1]}, r"seeds \[1\] are already in this result"),
    ],
)
def test_merge_refuses_other_work_or_a_seed_twice(tmp_path, changes, message):
    script = load_script("learning_results")
    with pytest.raises(SystemExit, match=message):
        script.merge_results(_args([1]), _earlier(tmp_path, **changes), {}, {})
