"""train-gaze: tiny image and Atari runs that learn, gaze.pt round trips, SMOTE's balance, and
one-line errors for an empty split or a model that does not fit the dataset."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from omegaconf import DictConfig, OmegaConf

from gazebench.gaze.data.atari_synth import write_atari_head_synth
from gazebench.gaze.data.kitchen_gaze import observer_ceiling, read_observer_maps
from gazebench.gaze.data.salicon import SaliconDataset, write_salicon_sample
from gazebench.gaze.losses import fixation_nll
from gazebench.gaze.models import FastHeatmap, TGaze, from_checkpoint
from gazebench.gaze.train import (
    GazeTrainSettings,
    atari_inputs,
    evaluate_image_model,
    smote_count,
    smote_pairs,
    temporal_neighbours,
    temporal_smote,
)
from gazebench.runtime.checkpoint import load_checkpoint
from gazebench.runtime.errors import CheckpointError, ConfigError, GazebenchError
from gazebench.runtime.hydra_entry import execute
from gazebench.runtime.metrics_log import read_metrics
from gazebench.tasks import train_gaze

IMAGE_METRICS = (
    "mse",
    "ssim",
    "kl",
    "cc",
    "nss",
    "auc_judd",
    "auc_borji",
    "sauc",
    "sim",
    "iou@0.3",
)
ATARI_METRICS = ("iou@0.3", "kl", "cc", "nss", "auc_judd")
DIFFICULTY_METRICS = ("difficulty_accuracy", "hard_recall", "hard_auc", "predicted_hard_fraction")


@pytest.fixture
def gaze_cfg(tiny_cfg):
    def _make(overrides: list[str] | None = None, sub: str = "run") -> DictConfig:
        return tiny_cfg(overrides, sub=sub, config_name="train_gaze")

    return _make


def _run(cfg: DictConfig) -> tuple[Path, dict, list[dict]]:
    from gazebench.runtime.hydra_entry import write_run_config

    train_gaze.validate(cfg)
    write_run_config(cfg)  # as the CLI does: <run dir>/config.yaml, validated
    train_gaze.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    return run_dir, summary, read_metrics(run_dir / "metrics.jsonl")


@pytest.fixture(scope="module")
def image_run(tmp_path_factory):
    """fast_heatmap on a kitchen-gaze set it generates itself (dataset.root=null)."""
    from conftest import make_cfg

    out = tmp_path_factory.mktemp("image") / "run"
    return (*_run(make_cfg("train_gaze", ["debug=tiny"], out)),)


@pytest.fixture(scope="module")
def atari(tmp_path_factory):
    """A synthetic Atari-HEAD root and one preprocessing cache shared by the Atari runs."""
    d = tmp_path_factory.mktemp("atari")
    write_atari_head_synth(d / "data", game="Breakout", trials=3, frames=40, seed=0)
    return d


def _atari_cfg(tmp_path_factory, atari: Path, overrides: list[str]) -> DictConfig:
    from conftest import make_cfg

    return make_cfg(
        "train_gaze",
        [
            "debug=tiny",
            "dataset=atari_head",
            f"dataset.root={atari / 'data'}",
            f"dataset.cache_dir={atari / 'cache'}",
            *overrides,
        ],
        tmp_path_factory.mktemp("run") / "run",
    )


@pytest.fixture(scope="module")
def tgaze_run(tmp_path_factory, atari):
    cfg = _atari_cfg(tmp_path_factory, atari, ["gaze_model=tgaze", "gaze_train.epochs=3"])
    return (*_run(cfg),)


# -- image models -----------------------------------------------------------------------------
def test_tiny_image_run_validation_loss_falls(image_run):
    run_dir, summary, rows = image_run
    assert [r["step"] for r in rows] == [0, 1, 2]  # epoch 0 is the untrained model
    assert rows[-1]["eval/loss"] < rows[0]["eval/loss"]
    for key in ("train/loss", *(f"eval/{m}" for m in IMAGE_METRICS)):
        assert math.isfinite(rows[-1][key]), key
    assert summary["kind"] == "image" and summary["model"] == "fast_heatmap"
    assert summary["metrics"]["eval/loss"] == pytest.approx(rows[-1]["eval/loss"])
    assert summary["dataset"]["generated"] and summary["dataset"]["images"]["val"] > 0
    # Checkpoints each epoch (debug=tiny writes at least two; latest.pt names the newest, for
    # resume=<run dir>), TensorBoard pictures.
    assert sorted(p.name for p in (run_dir / "checkpoints").iterdir()) == [
        "epoch_001.pt",
        "epoch_002.pt",
        "latest.pt",
    ]
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run_dir / "tb"))
    events.Reload()
    (picture, *_) = events.Images("gaze/val_frame_prediction_target")
    assert picture.width == 3 * 32 and picture.height == 2 * 32  # frame | pred | target, 2 rows


def test_gaze_pt_rebuilds_the_trained_model_with_no_config(image_run):
    run_dir, summary, _ = image_run
    model = from_checkpoint(run_dir / "gaze.pt", kind="image")
    assert isinstance(model, FastHeatmap) and model.resolution == 32
    state = load_checkpoint(run_dir / "gaze.pt", kind="image")  # the runtime's loader agrees
    assert state["resolution"] == 32 and state["model"] == "fast_heatmap"
    with pytest.raises(CheckpointError, match="atari"):
        from_checkpoint(run_dir / "gaze.pt", kind="atari")
    # The same weights as the last epoch's checkpoint, and the run's validation loss.
    last = from_checkpoint(run_dir / "checkpoints" / "epoch_002.pt")
    x = torch.rand(2, 3, 32, 32)
    torch.testing.assert_close(model(x), last(x))
    val = SaliconDataset(
        summary["dataset"]["root"], "val", resolution=32, sigma_px=19.0, use_maps=True
    )
    from conftest import make_cfg

    loss = make_cfg("train_gaze", ["debug=tiny"], run_dir).loss  # the model's default, nll
    assert loss == "nll"
    metrics, _ = evaluate_image_model(model, torch.utils.data.DataLoader(val, batch_size=8), loss)
    assert metrics["eval/loss"] == pytest.approx(summary["metrics"]["eval/loss"], rel=1e-5)


def test_observer_ceiling_is_logged_beside_the_model_and_above_an_untrained_one(image_run):
    run_dir, summary, rows = image_run
    ceiling = {k: rows[0][f"eval/ceiling_{k}"] for k in ("auc_judd", "cc", "auc_borji", "nss")}
    for r in rows:  # the same fixed reference beside every validation
        assert all(r[f"eval/ceiling_{k}"] == v for k, v in ceiling.items())
    assert summary["metrics"]["eval/ceiling_auc_judd"] == ceiling["auc_judd"]
    # Epoch 0 is the untrained model: the observer's own density predicts its fixations better.
    untrained = rows[0]
    assert ceiling["auc_judd"] > untrained["eval/auc_judd"] + 0.05
    assert ceiling["auc_borji"] > untrained["eval/auc_borji"] + 0.05
    assert ceiling["cc"] > untrained["eval/cc"] + 0.1
    assert 0.7 < ceiling["auc_judd"] < 1.0 and 0.3 < ceiling["cc"] < 1.0 and ceiling["nss"] > 1.0
    # It is the observer's maps of *these* images that score so: those of the neighbouring
    # views, shifted by one, score far lower.
    val = SaliconDataset(summary["dataset"]["root"], "val", resolution=32, sigma_px=19.0)
    density, expected = read_observer_maps(val)
    assert float(density.sum(dim=(1, 2, 3)).min()) == pytest.approx(1.0, abs=1e-3)
    right = observer_ceiling(val)
    assert right["ceiling_auc_judd"] == pytest.approx(ceiling["auc_judd"])
    shifted = observer_ceiling(val, (density.roll(1, 0), expected.roll(1, 0)))
    assert shifted["ceiling_auc_judd"] < right["ceiling_auc_judd"] - 0.05
    assert shifted["ceiling_cc"] < right["ceiling_cc"] - 0.1
    # The optimum of a map-matching loss (kl, mse) is the blurred map: its AUC-Judd is logged
    # beside the density's, and is the density's own when the blurred map is the density.
    # (Which is higher is the data's matter: at 84 px the blur costs 0.01, docs/results/gaze.)
    assert rows[0]["eval/ceiling_auc_judd_blurred"] == right["ceiling_auc_judd_blurred"]
    unblurred = observer_ceiling(val, (density, density))
    assert unblurred["ceiling_auc_judd_blurred"] == pytest.approx(right["ceiling_auc_judd"])
    assert shifted["ceiling_auc_judd_blurred"] < right["ceiling_auc_judd_blurred"] - 0.05


def test_data_without_observer_maps_has_no_ceiling(tmp_path):
    root = tmp_path / "salicon"
    write_salicon_sample(root, "val", "a", np.zeros((16, 16, 3), np.uint8), [np.eye(2) * 5])
    assert observer_ceiling(SaliconDataset(root, "val", resolution=16, sigma_px=2.0)) == {}


def test_kl_loss_for_image_models(gaze_cfg, capsys):
    cfg = gaze_cfg(["loss=kl", "gaze_train.epochs=1", "dataset.generate.n=6"])
    train_gaze.validate(cfg)
    metrics = train_gaze.run(cfg)
    assert metrics["eval/loss"] == pytest.approx(metrics["eval/kl"], rel=1e-4)
    # The final output puts the model's validation scores beside the observer's ceiling.
    (line,) = [x for x in capsys.readouterr().out.splitlines() if x.startswith("validation:")]
    model_part, ceiling_part = line.split(" | observer ceiling: ")
    assert f"auc_judd={metrics['eval/auc_judd']:.3f}" in model_part
    assert f"cc={metrics['eval/ceiling_cc']:.3f}" in ceiling_part


def test_nll_loss_for_image_models_is_the_fixations_log_likelihood(gaze_cfg, tmp_path):
    cfg = gaze_cfg(
        [
            "loss=nll",
            "gaze_train.epochs=12",
            "dataset.generate.n=6",
            "gaze_model.decoder_stride=2",
            "gaze_train.lr_schedule=constant",
        ]
    )
    train_gaze.validate(cfg)
    metrics = train_gaze.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    model = from_checkpoint(run_dir / "gaze.pt", kind="image")
    assert isinstance(model, FastHeatmap) and model.decoder_stride == 2
    # eval/loss is the validation fixations' NLL under the saved model's maps (nats per
    # fixation), below that of a uniform map, log(H * W).
    val = SaliconDataset(run_dir / "kitchen_gaze", "val", resolution=32, sigma_px=19.0)
    images, _, fixations = (
        torch.stack(t) for t in zip(*(val[i] for i in range(len(val))), strict=True)
    )
    with torch.no_grad():
        want = fixation_nll(model.eval()(images), fixations)
    assert metrics["eval/loss"] == pytest.approx(float(want), rel=1e-4)
    assert metrics["eval/loss"] < math.log(32 * 32)
    rows = read_metrics(run_dir / "metrics.jsonl")
    assert rows[-1]["eval/loss"] < rows[0]["eval/loss"] - 0.05  # epoch 0: the untrained model


# -- Atari models -----------------------------------------------------------------------------
@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_tiny_tgaze_run_loss_falls(tgaze_run):
    run_dir, summary, rows = tgaze_run
    train = [r for r in rows if "train/loss" in r]
    assert len(train) == 3
    assert train[-1]["train/loss"] < train[0]["train/loss"]
    assert rows[-1]["eval/loss"] < rows[0]["eval/loss"]
    for key in (*ATARI_METRICS, "difficulty_accuracy", "predicted_hard_fraction"):
        assert math.isfinite(rows[-1][f"eval/{key}"]), key
    assert all(f"eval/{k}" in rows[-1] for k in DIFFICULTY_METRICS)
    assert summary["kind"] == "atari"
    model = from_checkpoint(run_dir / "gaze.pt", kind="atari")
    assert isinstance(model, TGaze)
    with pytest.raises(CheckpointError, match="image"):
        from_checkpoint(run_dir / "gaze.pt", kind="image")  # what PPO's gaze=learned asks for


def _smoted_fraction(summary: dict, increase: float) -> float:
    """The hard share the difficulty loss sees with `increase` new hard samples per real one."""
    n, h = summary["dataset"]["frames"]["train"], summary["dataset"]["hard_states"]["train"]
    return (1 + increase) * h / (n + increase * h)


def test_temporal_smote_is_the_tgaze_default_and_raises_the_hard_fraction(tgaze_run):
    _, summary, rows = tgaze_run
    assert summary["smote"] == "temporal"  # not asked for: the default
    natural = summary["dataset"]["hard_fraction"]["train"]
    assert 0 < natural < 0.2 and summary["dataset"]["hard_states"]["train"] > 0
    # smote_increase 10 (the TAGIL code's): 10 new hard samples per real one.
    for r in rows[1:]:
        assert r["train/hard_fraction"] == pytest.approx(_smoted_fraction(summary, 10), abs=1e-6)
        assert r["train/hard_fraction"] > 3 * natural


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_feature_smote_none_and_agil_runs(tmp_path_factory, atari):
    _, summary, rows = _run(
        _atari_cfg(
            tmp_path_factory,
            atari,
            ["gaze_model=tgaze", "smote=feature", "difficulty.smote_increase=2"],
        )
    )
    assert rows[-1]["train/hard_fraction"] == pytest.approx(_smoted_fraction(summary, 2))
    _, summary, rows = _run(
        _atari_cfg(
            tmp_path_factory, atari, ["gaze_model=tgaze", "smote=none", "gaze_train.epochs=1"]
        )
    )
    assert rows[-1]["train/hard_fraction"] == pytest.approx(
        summary["dataset"]["hard_fraction"]["train"]
    )
    _, summary, rows = _run(
        _atari_cfg(tmp_path_factory, atari, ["gaze_model=agil", "gaze_train.epochs=1"])
    )
    assert summary["model"] == "agil" and "eval/difficulty_accuracy" not in rows[-1]
    assert summary["smote"] == "none"
    assert rows[-1]["eval/kl"] < rows[0]["eval/kl"]
    # AGIL's own gaze net: frame, flow and saliency branches (the TAGIL code's baseline)
    model = from_checkpoint(summary["gaze_checkpoint"], kind="atari")
    assert model.flow_branch is not None and model.saliency_branch is not None


def test_smote_pairs_a_hard_row_with_one_of_its_nearest_hard_neighbours():
    rng = np.random.default_rng(0)
    h = rng.normal(size=(10, 8)).astype(np.float32)
    assert smote_count(10, 10) == 100 and smote_count(0, 10) == 0
    i, j, lam = smote_pairs(h, 100, k_neighbors=3, rng=rng)
    assert len(i) == len(j) == len(lam) == 100 and np.all(i != j)
    dist = np.linalg.norm(h[:, None] - h[None], axis=-1)
    nearest = np.argsort(dist, axis=1)[:, 1:4]  # column 0 is the row itself
    assert all(jj in nearest[ii] for ii, jj in zip(i, j, strict=True))
    assert lam.min() >= 0 and lam.max() <= 1 and len(set(i)) > 5
    # Nothing asked for, no hard sample: nothing; one hard sample: copies of it.
    assert len(smote_pairs(h, 0, 3, rng)[0]) == 0 and len(smote_pairs(h[:0], 10, 3, rng)[0]) == 0
    one_i, one_j, _ = smote_pairs(h[:1], 4, 3, rng)
    assert one_i.tolist() == one_j.tolist() == [0, 0, 0, 0]


def test_feature_smote_mixes_live_features_of_the_pair(tgaze_run):
    from gazebench.gaze.data.atari_cache import AtariHeadArrays
    from gazebench.gaze.train import _mixed_features

    arrays = AtariHeadArrays(Path(tgaze_run[1]["dataset"]["cache"]), cache_hit=True)
    torch.manual_seed(0)
    net = TGaze(difficulty_grid=2).train()
    i, j, lam = np.array([5, 9, 5]), np.array([9, 12, 5]), np.array([0.25, 0.5, 0.9], np.float32)
    mixed = _mixed_features(net, arrays, i, j, lam, "cpu")
    assert mixed.requires_grad  # the encoder learns from synthetic samples too
    x = atari_inputs(arrays, np.array([5, 9, 12]))
    with torch.no_grad():
        f = dict(zip([5, 9, 12], net.features(x["frames"], x["flow"], x["saliency"]), strict=True))
    for k in range(3):
        expected = (1 - lam[k]) * f[int(i[k])] + lam[k] * f[int(j[k])]
        torch.testing.assert_close(mixed[k].detach(), expected)


def test_temporal_smote_pairs_a_hard_row_with_a_neighbour_of_its_trial():
    arrays = SimpleNamespace(trial_id=np.repeat([1, 2], 20), episode_id=np.full(40, -1))
    hard = np.zeros(40, dtype=bool)
    hard[[5, 19, 20, 30]] = True
    rows = np.setdiff1d(np.arange(40), [31])  # row 31 is in the other split
    prev_ok, next_ok = temporal_neighbours(arrays)
    i, j, lam = temporal_smote(rows, hard, prev_ok, next_ok, 2.0, np.random.default_rng(0))
    assert len(i) == 2 * 4
    assert set(i) == {5, 19, 20, 30} and np.all(np.abs(j - i) == 1)
    assert np.all(arrays.trial_id[i] == arrays.trial_id[j]) and np.isin(j, rows).all()
    assert np.all(j[i == 19] == 18) and np.all(j[i == 20] == 21) and np.all(j[i == 30] == 29)
    assert lam.min() >= 0 and lam.max() < 0.5


def test_atari_inputs_interpolate_every_input(tgaze_run):
    from gazebench.gaze.data.atari_cache import AtariHeadArrays

    arrays = AtariHeadArrays(Path(tgaze_run[1]["dataset"]["cache"]), cache_hit=True)
    a, b = atari_inputs(arrays, np.array([5])), atari_inputs(arrays, np.array([6]))
    mixed = atari_inputs(arrays, np.array([5]), np.array([6]), np.array([0.25]))
    for key in ("frames", "flow", "saliency", "gaze"):
        torch.testing.assert_close(mixed[key], 0.75 * a[key] + 0.25 * b[key])
    assert float(mixed["gaze"].sum()) == pytest.approx(1.0, abs=1e-5)


# -- bad input ------------------------------------------------------------------------------
def test_empty_image_split_is_one_line_exit_2(gaze_cfg, tmp_path, capsys):
    root = tmp_path / "salicon"
    for k in range(2):
        image = np.full((16, 16, 3), 40 * k, np.uint8)
        write_salicon_sample(root, "train", f"img{k}", image, [np.array([[3.0, 4.0]])])
    (root / "images" / "val").mkdir()
    (root / "fixations" / "val").mkdir()
    cfg = gaze_cfg([f"dataset.root={root}"])
    with pytest.raises(GazebenchError, match="split 'val'"):
        train_gaze.run(cfg)
    with pytest.raises(SystemExit) as exited:
        execute(cfg, train_gaze.run, train_gaze.validate)
    assert exited.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gazebench: error:") and "val" in err and "\n" not in err


def test_atari_set_with_one_chain_has_an_empty_val_split(gaze_cfg, tmp_path):
    write_atari_head_synth(tmp_path / "one", game="Breakout", trials=2, frames=4, seed=0)
    cfg = gaze_cfg(
        [
            "gaze_model=agil",
            "dataset=atari_head",
            f"dataset.root={tmp_path / 'one'}",
            f"dataset.cache_dir={tmp_path / 'cache'}",
        ]
    )
    train_gaze.validate(cfg)
    with pytest.raises(GazebenchError, match="split 'val'.*1 load_trial chain"):
        train_gaze.run(cfg)


@pytest.mark.parametrize(
    ("overrides", "needles"),
    [
        (["gaze_model=agil"], ("gaze_model=agil", "dataset=salicon", "dataset=atari_head")),
        (["gaze_model=tgaze"], ("gaze_model=tgaze", "dataset=salicon")),
        (["dataset=atari_head"], ("gaze_model=fast_heatmap", "dataset=atari_head", "agil")),
        (["gaze_model=resnet_heatmap", "dataset=atari_head"], ("gaze_model=resnet_heatmap",)),
    ],
)
def test_model_dataset_mismatch_names_both(gaze_cfg, overrides, needles):
    with pytest.raises(ConfigError) as err:
        train_gaze.validate(gaze_cfg(overrides))
    for needle in needles:
        assert needle in str(err.value)


@pytest.mark.parametrize(
    ("overrides", "needle"),
    [
        (["loss=huber"], "loss='huber'"),
        (["gaze_model.decoder_stride=3"], "gaze_model.decoder_stride=3: must be one of 4, 2"),
        (["gaze_model.width=0"], "gaze_model.width=0: must be an integer >= 1"),
        (
            ["gaze_model.prior=centre"],
            "gaze_model.prior='centre': must be one of none, learned, gated",
        ),
        (
            ["gaze_model=resnet_heatmap", "gaze_model.prior=1"],
            "gaze_model.prior=1: must be one of none, learned, gated",
        ),
        (["gaze_train.lr_schedule=step"], "gaze_train.lr_schedule='step': must be one of"),
        (
            ["gaze_model=resnet_heatmap", "gaze_model.decoder=fpn"],
            "gaze_model.decoder='fpn': must be one of plain, unet",
        ),
        (["gaze_model=tgaze", "dataset=atari_head", "loss=mse"], "loss=mse"),
        (["smote=feature"], "smote=feature"),
        (["gaze_model=agil", "dataset=atari_head", "smote=temporal"], "smote=temporal"),
        (["smote=random"], "smote='random'"),
        (
            ["gaze_model=tgaze", "dataset=atari_head", "dataset.flow_mode=magnitude"],
            "gaze_model.flow_channels",
        ),
        (
            ["gaze_model=tgaze", "dataset=atari_head", "dataset.synth.trials=2"],
            "dataset.synth.trials=2",
        ),
        (["gaze_model=agil", "dataset=atari_head", "dataset.game=pong"], "dataset.game='pong'"),
        (
            ["gaze_model=agil", "dataset=atari_head", "dataset.resolution=32"],
            "dataset.resolution=32",
        ),
        (
            ["gaze_model=tgaze", "dataset=atari_head", "difficulty.focal_alpha=2"],
            "difficulty.focal_alpha",
        ),
        (["gaze_train.epochs=0"], "gaze_train.epochs=0"),
        (["gaze_train.lr=0"], "gaze_train.lr=0"),
        (["dataset.root=/no/such/folder"], "dataset.root=/no/such/folder"),
        (["dataset.generate.n=1"], "dataset.generate.n=1"),
        (["dataset.generate.observer.n_fixations=0"], "dataset.generate.observer.n_fixations"),
    ],
)
def test_bad_values_are_one_line_config_errors(gaze_cfg, overrides, needle):
    with pytest.raises(ConfigError) as err:
        train_gaze.validate(gaze_cfg(overrides))
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_bad_model_weights_fail_before_any_data_is_written(gaze_cfg):
    cfg = gaze_cfg(["gaze_model=resnet_heatmap", "gaze_model.weights=/no/such/weights.pt"])
    with pytest.raises(ConfigError, match="gaze_model.weights"):
        train_gaze.run(cfg)
    assert not (Path(cfg.paths.output_dir) / "kitchen_gaze").exists()


def test_hflip_mirrors_image_and_map_together_and_off_changes_nothing(tmp_path):
    from torch.utils.data import TensorDataset

    from gazebench.gaze.train import GazeTrainSettings, train_image_model
    from gazebench.runtime.metrics_log import MetricLogger

    g = torch.Generator().manual_seed(0)
    images = torch.rand(16, 3, 16, 16, generator=g)
    maps = torch.zeros(16, 1, 16, 16)
    maps[..., :4] = 1.0  # every map on the left edge: a flip puts it on the right
    data = TensorDataset(images, maps, maps)

    def seen(hflip: bool) -> list[tuple[torch.Tensor, torch.Tensor]]:
        torch.manual_seed(0)
        model = FastHeatmap(resolution=16, width=4)
        pairs: list = []
        real = model.forward
        model.forward = lambda x: (pairs.append(x.clone()), real(x))[1]
        losses: list = []
        loss = gaze_train_loss(losses)
        settings = GazeTrainSettings(
            epochs=2, batch_size=8, lr=1e-3, weight_decay=0.0, images=0, seed=0, hflip=hflip
        )
        import gazebench.gaze.train as gt

        saved, gt.image_loss = gt.image_loss, lambda name: loss
        try:
            with MetricLogger(tmp_path / f"h{hflip}", tensorboard=False) as logger:
                train_image_model(model, data, data, "kl", settings, logger)
        finally:
            gt.image_loss = saved
        return list(zip(pairs, losses, strict=False))

    plain, flipped = seen(False), seen(True)
    again = seen(False)
    assert all(torch.equal(a[0], b[0]) for a, b in zip(plain, again, strict=True))
    n_flipped = 0
    for x, heat in flipped:
        for xi, hi in zip(x, heat, strict=True):
            if not any(
                torch.equal(xi, im) for im in images
            ):  # the image is a mirrored training image, and its map is mirrored too
                assert any(torch.equal(xi, im.flip(-1)) for im in images)
                assert hi[..., -4:].min() == 1.0 and hi[..., :-4].max() == 0.0
                n_flipped += 1
            else:
                assert hi[..., :4].min() == 1.0
    assert 0 < n_flipped < 32  # about half of 2 epochs x 16 training pairs


def gaze_train_loss(record: list):
    """A KL loss that records the target maps it is given (the training pairs)."""
    from gazebench.gaze.train import image_loss

    kl = image_loss("kl")

    def loss(pred, target, fixations):
        record.append(target.clone())
        return kl(pred, target, fixations)

    return loss


def _weights(run_dir: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(run_dir / "gaze.pt")["state_dict"]


def _resumed_equals_uninterrupted(make, overrides: list[str], epochs: int, stop: int):
    """A run stopped after `stop` epochs and resumed (`resume=<run dir>`) to `epochs` ends
    bitwise where an uninterrupted run of `epochs` does: weights, metrics and the log."""
    full, _, full_rows = _run(make([*overrides, f"gaze_train.epochs={epochs}"], "full"))
    part, _, _ = _run(make([*overrides, f"gaze_train.epochs={stop}"], "part"))
    cont, summary, cont_rows = _run(
        make([*overrides, f"gaze_train.epochs={epochs}", f"resume={part}"], "cont")
    )
    a, b = _weights(full), _weights(cont)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
    strip = ("time/",)  # wall-clock figures differ

    def clean(rows):
        return [{k: v for k, v in r.items() if not k.startswith(strip)} for r in rows]

    assert clean(cont_rows) == clean(full_rows)
    assert [r["step"] for r in cont_rows] == list(range(epochs + 1))
    return summary


def test_an_image_run_resumed_from_an_epoch_checkpoint_equals_an_uninterrupted_one(gaze_cfg):
    # mirrored views draw from their own stream, and the shuffle from the loader's
    _resumed_equals_uninterrupted(gaze_cfg, ["gaze_train.hflip=true"], epochs=3, stop=1)


def test_epoch_lr_by_hand():
    from gazebench.gaze.train import epoch_lr

    def settings(schedule):
        return GazeTrainSettings(
            epochs=4,
            batch_size=1,
            lr=1e-3,
            weight_decay=0.0,
            images=0,
            seed=0,
            lr_schedule=schedule,
        )

    assert [epoch_lr(settings("constant"), e) for e in (1, 4)] == [1e-3, 1e-3]
    cosine = [epoch_lr(settings("cosine"), e) for e in (1, 2, 3, 4)]
    want = [1e-3 * 0.5 * (1 + math.cos(math.pi * k / 4)) for k in range(4)]
    assert cosine == pytest.approx(want) and cosine[0] == 1e-3 and cosine[2] == pytest.approx(5e-4)
    with pytest.raises(ValueError, match="lr_schedule"):
        epoch_lr(settings("step"), 1)


def test_a_cosine_run_logs_its_rates_and_resumes_from_an_epoch_checkpoint_exactly(gaze_cfg):
    # A run killed after epoch 1 goes on from checkpoints/epoch_001.pt with the same epochs:
    # the cosine rates are a function of the epoch, so it ends bitwise where the full run does.
    overrides = ["gaze_train.lr_schedule=cosine", "gaze_train.epochs=3", "train.keep_checkpoints=3"]
    full, _, full_rows = _run(gaze_cfg(overrides, "full"))
    assert [r["train/lr"] for r in full_rows[1:]] == pytest.approx(
        [1e-3 * 0.5 * (1 + math.cos(math.pi * k / 3)) for k in range(3)]
    )
    epoch1 = full / "checkpoints" / "epoch_001.pt"
    cont, _, cont_rows = _run(gaze_cfg([*overrides, f"resume={epoch1}"], "cont"))
    a, b = _weights(full), _weights(cont)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)

    def clean(rows):
        return [{k: v for k, v in r.items() if not k.startswith("time/")} for r in rows]

    assert clean(cont_rows) == clean(full_rows)


def test_a_tgaze_run_with_smote_resumes_exactly(tmp_path_factory, atari):
    def make(overrides, sub):
        return _atari_cfg(tmp_path_factory, atari, ["gaze_model=tgaze", *overrides])

    summary = _resumed_equals_uninterrupted(make, [], epochs=3, stop=2)
    assert summary["smote"] == "temporal"  # its draws come from the resumed numpy stream


def test_a_shifted_tgaze_run_resumes_exactly_and_shifts_its_training_inputs(
    tmp_path_factory, atari
):
    def make(overrides, sub):
        return _atari_cfg(tmp_path_factory, atari, ["gaze_model=tgaze", *overrides])

    # the shifts draw from their own stream, saved in each epoch checkpoint
    _resumed_equals_uninterrupted(make, ["gaze_train.shift=3"], epochs=3, stop=2)
    plain, _, plain_rows = _run(make(["gaze_train.epochs=1"], "plain"))
    shifted, _, shifted_rows = _run(make(["gaze_train.epochs=1", "gaze_train.shift=3"], "s"))
    assert plain_rows[0] == shifted_rows[0]  # the same start (validation is never shifted)
    assert plain_rows[1]["train/loss"] != shifted_rows[1]["train/loss"]


def test_random_shift_moves_every_input_of_a_sample_together():
    from gazebench.gaze.train import random_shift

    g = torch.Generator().manual_seed(0)
    base = torch.arange(2 * 12 * 12, dtype=torch.float32).view(2, 1, 12, 12)
    x = {"frames": base.repeat(1, 4, 1, 1), "gaze": base.clone(), "flow": base.repeat(1, 2, 1, 1)}
    assert random_shift(x, 0, g) is x
    out = random_shift(x, 2, torch.Generator().manual_seed(0))
    offsets = torch.randint(0, 5, (2, 2), generator=torch.Generator().manual_seed(0)).tolist()
    padded = torch.nn.functional.pad(base, (2, 2, 2, 2), mode="replicate")
    for i, (dy, dx) in enumerate(offsets):
        want = padded[i, :, dy : dy + 12, dx : dx + 12]
        for key, channels in (("frames", 4), ("gaze", 1), ("flow", 2)):
            assert torch.equal(out[key][i], want.expand(channels, 12, 12)), key
    assert out["frames"].shape == x["frames"].shape


def test_shift_on_an_image_model_names_hflip(gaze_cfg):
    with pytest.raises(ConfigError, match=r"gaze_train.shift=2: only the Atari gaze models"):
        train_gaze.validate(gaze_cfg(["gaze_train.shift=2"], "x"))
    with pytest.raises(ConfigError, match=r"gaze_train.shift=-1: must be an integer >= 0"):
        train_gaze.validate(gaze_cfg(["gaze_train.shift=-1"], "y"))


def test_a_run_recorded_before_a_key_existed_resumes(gaze_cfg):
    # A run made before gaze_train.shift existed recorded no such key; it had shift 0 then.
    part, _, _ = _run(gaze_cfg(["gaze_train.epochs=1"], "part"))
    latest = part / "checkpoints" / "latest.pt"
    state = torch.load(latest, weights_only=False)
    del state["resume_config"]["gaze_train"]["shift"]
    old = part / "checkpoints" / "old.pt"
    torch.save(state, old)
    train_gaze.validate(gaze_cfg(["gaze_train.epochs=2", f"resume={old}"], "cont"))
    with pytest.raises(ConfigError, match=r"different config \(gaze_train.shift: 0 -> 2"):
        train_gaze.validate(
            gaze_cfg(["gaze_train.epochs=2", "gaze_train.shift=2", f"resume={old}"], "no")
        )


def test_resume_is_refused_for_another_config_or_a_finished_model(gaze_cfg):
    part, _, _ = _run(gaze_cfg(["gaze_train.epochs=1"], "part"))
    with pytest.raises(ConfigError, match=r"resume=.*different config \(gaze_train.lr"):
        train_gaze.validate(gaze_cfg(["gaze_train.lr=0.5", f"resume={part}"], "b"))
    with pytest.raises(CheckpointError, match="not a train-gaze epoch checkpoint"):
        train_gaze.validate(gaze_cfg([f"resume={part / 'gaze.pt'}"], "c"))


def test_the_head_recall_script_scores_validation_as_the_run_did(tgaze_run):
    """scripts/difficulty_head_recall.py (docs/results/tagil) rebuilds the run's data and head;
    on validation it must give the numbers the run logged, so its training-set figures can be
    read beside them."""
    from conftest import load_script

    script = load_script("difficulty_head_recall")
    run_dir, summary, _ = tgaze_run
    got = script.head_recall(str(run_dir))
    m = summary["metrics"]
    assert got["val"]["predicted_hard"] == round(m["eval/predicted_hard_fraction"], 3)
    assert got["val"]["true_hard"] == round(m["eval/hard_fraction"], 3)
    if m["eval/hard_fraction"] > 0:
        assert got["val"]["recall"] == round(m["eval/hard_recall"], 3)
        assert got["val"]["auc"] == pytest.approx(round(m["eval/hard_auc"], 3), abs=1e-3)
    assert 0.0 <= got["train"]["recall"] <= 1.0 and got["train"]["true_hard"] > 0
    assert 0.0 <= got["train"]["auc"] <= 1.0


def test_hard_auc_ranks_hard_states_and_is_nan_without_both_classes():
    from gazebench.gaze.train import hard_auc

    hard = np.array([False, False, True, True])
    assert hard_auc(hard, np.array([-2.0, -1.0, 1.0, 2.0])) == 1.0
    assert hard_auc(hard, np.array([2.0, 1.0, -1.0, -2.0])) == 0.0  # ranked backwards
    assert hard_auc(hard, np.zeros(4)) == 0.5
    assert math.isnan(hard_auc(np.zeros(4, bool), np.arange(4.0)))
    assert math.isnan(hard_auc(np.ones(4, bool), np.arange(4.0)))


def test_cue_probe_counts_runs_and_replays_the_synthetic_set(tmp_path, tgaze_run):
    """scripts/difficulty_cue_probe.py (docs/results/tagil): its run counts stop at trial
    boundaries; its classifier reports AUCs per epoch; its replay of a synthetic set finds the
    cached set's hard decisions, split by split (same seed, same bytes)."""
    from conftest import load_script, make_cfg

    script = load_script("difficulty_cue_probe")
    trial = np.array([1, 1, 1, 2, 2, 2])
    assert script.runs_of(np.array([1, 1, 0, 1, 1, 0], bool), trial) == 2
    assert script.runs_of(np.array([0, 1, 1, 1, 0, 1], bool), trial) == 3  # split at 1 -> 2

    run_dir, _, _ = tgaze_run
    header, *epochs = script.probe(OmegaConf.load(run_dir / "config.yaml"), "grid", 1, 2)
    assert header["hard_runs"]["train"] <= header["hard_states"]["train"]
    assert header["hard_runs"]["train"] > 0
    assert [e["epoch"] for e in epochs] == [0, 1]
    assert all(0.0 <= e["train_auc"] <= 1.0 for e in epochs)

    cfg = make_cfg(
        "train_gaze",
        [
            "debug=tiny",
            "dataset=atari_head",
            "dataset.synth.trials=3",
            "dataset.synth.frames=40",
            f"dataset.cache_dir={tmp_path / 'cache'}",
        ],
        tmp_path / "run",
    )
    got = script.encounters(cfg)
    _, info = script._atari_data(cfg)
    for split in ("train", "val"):
        assert got[split]["hard_decisions"] == info["hard_states"][split]
        assert 0 <= got[split]["encounters"] <= 40


def test_cue_probe_pixel_rule_measures_player_to_ghost_outside_the_house(tmp_path):
    from conftest import load_script, make_cfg

    from gazebench.gaze.data.atari_synth import MsPacmanDemonstrator as demo

    script = load_script("difficulty_cue_probe")
    frame = np.zeros((210, 160, 3), np.uint8)
    assert script.ghost_distance(frame) == math.inf  # nothing drawn
    frame[20:22, 30:32] = demo.player_rgb  # centre (20.5, 30.5)
    frame[84, 80] = demo.ghost_rgb[0]  # inside the ghost house: not a threat
    assert script.ghost_distance(frame) == math.inf
    frame[20, 40] = demo.ghost_rgb[3]
    assert script.ghost_distance(frame) == pytest.approx(math.hypot(0.5, 9.5))

    cfg = make_cfg(
        "train_gaze",
        [
            "debug=tiny",
            "dataset=atari_head",
            "dataset.game=MsPacman",
            "dataset.synth.trials=3",
            "dataset.synth.frames=60",
            f"dataset.cache_dir={tmp_path / 'cache'}",
        ],
        tmp_path / "run",
    )
    got = script.pixel_rule(cfg)
    assert got["train"]["frames"] > 0 and got["val"]["frames"] > 0
    for split in ("train", "val"):
        auc = got[split]["rule_auc"]
        assert math.isnan(auc) or 0.0 <= auc <= 1.0


def test_the_prior_check_script_scores_its_mixes_on_the_runs_own_set(
    image_run, capsys, monkeypatch
):
    """scripts/gaze_prior_check.py (docs/results/gaze) on a run that wrote kitchen_gaze/: its
    saliency mixes each print an AUC-Judd in [0, 1]."""
    import sys

    from conftest import load_script

    script = load_script("gaze_prior_check")
    run_dir, _, _ = image_run
    monkeypatch.setattr(sys, "argv", ["gaze_prior_check.py", str(run_dir)])
    script.main()
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if "saliency mix" in ln]
    assert len(lines) == 4
    for ln in lines:
        auc = float(ln.split("AUC-Judd:")[1].split()[0])
        assert 0.0 <= auc <= 1.0
    assert "Itti-Koch saliency alone" in out


def test_default_image_model_is_what_the_default_train_gaze_builds(gaze_cfg):
    # The bench times this model when no trained one fits: it must be the default's.
    cfg = gaze_cfg(["dataset.resolution=48"])
    built = train_gaze._build_model(cfg)
    model = train_gaze.default_image_model(48)
    assert type(model) is type(built) and model.init_kwargs == built.init_kwargs
    assert model.init_kwargs["resolution"] == 48
