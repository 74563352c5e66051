"""TAGIL's gaze side: its IoU definition, its gaze-map targets, and a T-Gaze difficulty head
that learns to find hard states on the synthetic demonstrations."""

from __future__ import annotations

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from gazebench.gaze.metrics import iou_at
from gazebench.gaze.train import TAGIL_IOU_TARGET_THRESHOLD, iou_tagil, tagil_target_masks


def test_iou_tagil_thresholds_the_prediction_at_the_batch_mean_plus_std():
    pred = torch.zeros(3, 1, 4, 4)
    pred[0, 0, 0, :2] = 0.5  # two pixels
    pred[1, 0, 3, 3] = 1.0  # one pixel
    pred[2] = 1 / 16  # uniform: below the batch's mean + std everywhere
    target = torch.zeros(3, 1, 4, 4, dtype=torch.bool)
    target[0, 0, 0, 0] = True
    target[1, 0, 2, 2] = True
    # mean + std over all 48 values: 0.0625 + 0.169 = 0.232 -> {(0,0), (0,1)}, {(3,3)}, {}
    scores = iou_tagil(pred, target)
    assert scores.tolist() == pytest.approx([0.5, 0.0, 0.0])
    # our iou@0.3 min-max scales each map instead: the uniform map is empty there as well,
    # but a lone map's threshold does not depend on the others in its batch
    alone = iou_tagil(pred[2:], torch.ones(1, 1, 4, 4, dtype=torch.bool))
    assert alone.tolist() == [0.0]  # a constant batch: nothing exceeds mean + std
    assert iou_at(pred[:1], target[:1].float()).item() == pytest.approx(0.5)


def _reference_tagil_map(points_xy: np.ndarray) -> np.ndarray:
    """The TAGIL code's gaze map at 84 px, one sample at a time (its generate_gaze_map)."""
    gaze_map = np.zeros((84, 84), np.float32)
    for x, y in points_xy:
        x, y = int(x * 84 / 160), int(y * 84 / 210)
        if 0 <= x < 84 and 0 <= y < 84:
            temp = np.zeros((84, 84), np.float32)
            cv2.circle(temp, (x, y), 1, 1, -1)
            gaze_map += cv2.GaussianBlur(temp, (17, 17), 0)
    return np.clip(gaze_map, 0, 1)


def test_tagil_target_masks_match_the_reference_construction():
    rng = np.random.default_rng(0)
    frames = [
        np.array([[80.0, 100.0]]),  # one sample: a peak of ~0.09, below 0.3
        np.repeat([[80.0, 100.0]], 20, axis=0),  # a fixation: a blob around it
        np.concatenate([rng.normal([40, 60], 3, (150, 2)), rng.normal([120, 180], 3, (60, 2))]),
        np.array([[1.0, 1.0]] * 30),  # at the corner: the blur meets the border
    ]
    offsets = np.cumsum([0] + [len(f) for f in frames])
    labels = SimpleNamespace(
        frame_ids=[str(i) for i in range(len(frames))],
        gaze=lambda i: np.concatenate(frames)[offsets[i] : offsets[i + 1]],
    )
    arrays = SimpleNamespace(
        frames=np.zeros((len(frames), 84, 84), np.uint8),
        trial_id=np.zeros(len(frames), np.int32),
        frame_id=np.array(labels.frame_ids),
    )
    masks = tagil_target_masks({0: labels}, arrays, np.arange(len(frames)))
    for mask, points in zip(masks, frames, strict=True):
        np.testing.assert_array_equal(
            mask, _reference_tagil_map(points) > TAGIL_IOU_TARGET_THRESHOLD
        )
    assert not masks[0].any() and masks[1].any() and masks[1][int(100 * 84 / 210), 42]
    assert masks[2].sum() > masks[1].sum() and masks[3][0, 0]


@pytest.mark.heavy  # the default set (3,000 frames at 84 px) and 10 epochs: minutes on one thread
def test_default_tgaze_run_learns_to_find_hard_states(tmp_path):
    """`gazebench train-gaze gaze_model=tgaze dataset=atari_head` on its defaults: a synthetic set
    with over 100 hard training states and more training than validation frames, on which
    the difficulty head finds half the hard validation states and does not collapse."""
    from conftest import make_cfg

    from gazebench.tasks import train_gaze

    overrides = ["gaze_model=tgaze", "dataset=atari_head", "train.threads=1", "dataset.threads=1"]
    cfg = make_cfg("train_gaze", [*overrides, "train.tensorboard=false"], tmp_path / "run")
    train_gaze.validate(cfg)
    metrics = train_gaze.run(cfg)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    data = summary["dataset"]
    assert data["generated"] and summary["smote"] == "temporal"
    assert data["hard_states"]["train"] >= 100
    assert data["frames"]["train"] > data["frames"]["val"]
    assert metrics["eval/hard_recall"] >= 0.5
    assert metrics["eval/predicted_hard_fraction"] >= 0.25 * metrics["eval/hard_fraction"]
    assert metrics["eval/iou_tagil"] > 0.3 and metrics["eval/kl"] < 1.0  # it learned gaze too


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
@pytest.mark.parametrize("game", ["Breakout", "MsPacman"])
def test_the_default_synthetic_set_has_enough_hard_states_to_learn_from(tmp_path, game):
    """conf/dataset/atari_head.yaml's synthetic set of each game, split as train-gaze and
    train-tagil split it: over 100 hard states in train, and more training frames than
    validation frames."""
    from conftest import make_cfg

    from gazebench.gaze.data.atari_head import AtariHeadDataset, split_trials
    from gazebench.gaze.data.atari_synth import synthetic_root

    overrides = ["gaze_model=tgaze", "dataset=atari_head", f"dataset.game={game}"]
    cfg = make_cfg("train_gaze", overrides, tmp_path / "run")
    d = cfg.dataset
    root = synthetic_root(d.synth, int(d.synth.seed), tmp_path / "cache")
    with AtariHeadDataset(root, str(d.game)) as ds:
        train, val = split_trials(ds.trials, float(d.val_fraction), int(d.split_seed))
        counts = {}
        for name, trials in (("train", train), ("val", val)):
            durations = np.concatenate([ds.read_labels(t).duration_ms for t in trials])
            counts[name] = (len(durations), int((durations > d.hard_threshold_ms).sum()))
    assert counts["train"][1] >= 100
    assert counts["train"][0] > counts["val"][0] and counts["val"][1] > 0


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_tgaze_head_finds_hard_states_on_a_small_synthetic_set(tmp_path):
    """A real T-Gaze run (defaults: temporal SMOTE, focal loss) on a small synthetic Breakout
    set at 48 px, 4 epochs, one thread: the head finds at least half the hard validation
    states, more of them than of all states (it is not flagging at random), and passes the
    tagil ablation's collapse check."""
    from conftest import make_cfg

    from gazebench.tasks import train_gaze

    overrides = [
        "gaze_model=tgaze",
        "dataset=atari_head",
        "dataset.resolution=48",
        "dataset.synth.trials=4",
        "dataset.synth.frames=300",
        "dataset.threads=1",
        "gaze_train.epochs=4",
        "train.threads=1",
        "train.tensorboard=false",
        "gaze_train.images=0",
        "difficulty.min_predicted_hard_ratio=0.25",
    ]
    cfg = make_cfg("train_gaze", overrides, tmp_path / "run")
    train_gaze.validate(cfg)
    metrics = train_gaze.run(cfg)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["smote"] != "none" and summary["dataset"]["hard_states"]["val"] >= 10
    assert metrics["eval/hard_recall"] >= 0.5
    assert metrics["eval/hard_recall"] > metrics["eval/predicted_hard_fraction"]
    assert metrics["eval/predicted_hard_fraction"] >= 0.25 * metrics["eval/hard_fraction"]


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_a_collapsed_difficulty_head_fails_the_run_in_one_line(capsys, runs_dir):
    """difficulty.min_predicted_hard_ratio=r: a head predicting fewer than r x the true share
    of hard states fails the run, exit 2, one line, no run dir (r = 1000 cannot be met)."""
    from gazebench import cli

    def exit_code(args: list[str]) -> int:
        try:
            return cli.main(args)
        except SystemExit as e:  # an error found while running, not in the precheck
            return int(e.code)

    argv = ["train-gaze", "debug=tiny", "gaze_model=tgaze", "dataset=atari_head"]
    argv += ["dataset.synth.frames=120", "gaze_train.epochs=1"]
    assert exit_code([*argv, "difficulty.min_predicted_hard_ratio=1000"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "difficulty head has collapsed" in err and "min_predicted_hard_ratio=1000" in err
    assert not any((runs_dir / "train-gaze").rglob("gaze.pt"))
    assert exit_code([*argv, "difficulty.min_predicted_hard_ratio=-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "difficulty.min_predicted_hard_ratio=-1: must be in [0, inf]" in err


def test_the_collapse_check_compares_predicted_with_true_share():
    from gazebench.runtime.errors import GazebenchError
    from gazebench.tasks.train_gaze import _check_difficulty_head

    ok = {"eval/predicted_hard_fraction": 0.02, "eval/hard_fraction": 0.08}
    _check_difficulty_head(ok, 0.25)  # exactly a quarter passes
    _check_difficulty_head({**ok, "eval/predicted_hard_fraction": 0.0}, None)  # off
    for bad in (0.0199, float("nan")):
        with pytest.raises(GazebenchError, match="collapsed: it calls"):
            _check_difficulty_head({**ok, "eval/predicted_hard_fraction": bad}, 0.25)
