"""`gazebench data`: kitchen-gaze round trip through the SALICON loader, atari-head-synth through
the Atari-HEAD loader, and one-line errors for bad arguments."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from gazebench import cli
from gazebench.envs.kitchen import seed_range
from gazebench.gaze.data.atari_head import META_FILE, AtariHeadDataset
from gazebench.gaze.data.kitchen_gaze import INDEX_FILE
from gazebench.gaze.data.salicon import SaliconDataset, read_salicon_fixations
from gazebench.runtime.errors import ConfigError
from gazebench.tasks import data

KITCHEN = ["action=kitchen-gaze", "n=8", "layouts=2", "observers=2"]


@pytest.fixture(scope="module")
def kitchen_set(tmp_path_factory) -> tuple[Path, dict]:
    from conftest import make_cfg

    out = tmp_path_factory.mktemp("kitchen") / "run"
    cfg = make_cfg("data", ["debug=tiny", *KITCHEN], out)
    data.validate(cfg)
    return out, data.run(cfg)


def test_kitchen_gaze_reads_back_through_the_salicon_loader(kitchen_set):
    root, result = kitchen_set
    assert result["images"] == {"train": 6, "val": 2}
    for split, n in result["images"].items():
        ds = SaliconDataset(root, split, resolution=32, sigma_px=3.0)
        assert len(ds) == n
        image, heatmap, fixations = ds[0]
        assert image.shape == (3, 32, 32) and heatmap.shape == (1, 32, 32)
        assert float(heatmap.max()) == pytest.approx(1.0) and fixations.sum() >= 1
        assert all(p is not None for p in ds.map_paths)  # the observers' map was written
        # Two observers, each with the configured number of fixations (observer.n_fixations).
        observers, resolution = read_salicon_fixations(
            root / "fixations" / split / f"{ds.image_paths[0].stem}.mat"
        )
        assert resolution == (32, 32)
        assert [len(o) for o in observers] == [10, 10]
        assert all(((o >= 1) & (o <= 32)).all() for o in observers)  # 1-based pixels
    summary = json.loads((root / "summary.json").read_text())
    assert summary["metrics"]["images"] == result["images"]


def test_kitchen_gaze_keeps_the_observer_maps_of_val_unless_asked_for_all(kitchen_set, tmp_path):
    from conftest import make_cfg

    root, _ = kitchen_set
    assert sorted(p.name for p in (root / "observer").iterdir()) == ["val"]
    assert len(list((root / "observer" / "val").glob("*.npz"))) == 2
    cfg = make_cfg("data", ["debug=tiny", *KITCHEN, "observer_maps=all"], tmp_path / "all")
    data.validate(cfg)
    data.run(cfg)
    for split, n in (("train", 6), ("val", 2)):
        assert len(list((tmp_path / "all" / "observer" / split).glob("*.npz"))) == n
    # The val maps are the same either way: the ceiling does not depend on the choice.
    name = "kitchen_val_000001.npz"
    with np.load(root / "observer" / "val" / name) as a:
        with np.load(tmp_path / "all" / "observer" / "val" / name) as b:
            np.testing.assert_array_equal(a["density"], b["density"])


def test_kitchen_gaze_uses_training_layouts_and_holds_val_layouts_out(kitchen_set):
    root, result = kitchen_set
    lo, hi = seed_range("train")
    seeds = result["layout_seeds"]
    assert all(lo <= s < hi for s in seeds["train"] + seeds["val"])
    assert not set(seeds["train"]) & set(seeds["val"])
    with (root / INDEX_FILE).open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8
    assert {int(r["layout_seed"]) for r in rows if r["split"] == "val"} == set(seeds["val"])
    # Poses near the target show it; about near_target_fraction of images are such poses.
    near = [r for r in rows if r["near_target"] == "1"]
    assert near and any(float(r["target_visible_fraction"]) > 0 for r in near)


def test_kitchen_gaze_is_reproducible(kitchen_set, tmp_path):
    from conftest import make_cfg

    root, _ = kitchen_set
    cfg = make_cfg("data", ["debug=tiny", *KITCHEN], tmp_path / "again")
    data.run(cfg)
    for name in ("kitchen_train_000003", "kitchen_val_000001"):
        split = name.split("_")[1]
        a, _ = read_salicon_fixations(root / "fixations" / split / f"{name}.mat")
        b, _ = read_salicon_fixations(tmp_path / "again" / "fixations" / split / f"{name}.mat")
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x, y)
        assert (root / "images" / split / f"{name}.png").read_bytes() == (
            tmp_path / "again" / "images" / split / f"{name}.png"
        ).read_bytes()


def test_kitchen_gaze_refuses_a_folder_that_holds_a_dataset(kitchen_set, tiny_cfg):
    root, _ = kitchen_set
    cfg = tiny_cfg([*KITCHEN, f"out={root}"], config_name="data")
    with pytest.raises(ConfigError, match="already holds a dataset"):
        data.validate(cfg)


def test_atari_head_synth_writes_the_atari_head_format(runs_dir, tmp_path, capsys):
    out = tmp_path / "atari"
    rc = cli.main(
        ["data", "atari-head-synth", "game=MsPacman", "trials=2", "frames=6", f"out={out}"]
    )
    assert rc == 0
    assert (out / META_FILE).is_file()
    with AtariHeadDataset(out, "mspacman") as ds:
        assert len(ds.trials) == 2
        # 6 decisions, then the writer's final all-null row (it keeps its frame id).
        assert len(ds.read_labels(ds.trials[0])) == 6 + 1
    run_dir = Path(capsys.readouterr().out.strip().splitlines()[-1].removeprefix("run_dir="))
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["metrics"]["trials"] == 2 and summary["metrics"]["frames"] == 12


def test_atari_head_synth_defaults_to_the_run_dir(tiny_cfg):
    cfg = tiny_cfg(["action=atari-head-synth", "trials=1", "frames=3"], config_name="data")
    data.validate(cfg)
    data.run(cfg)
    assert (Path(cfg.paths.output_dir) / META_FILE).is_file()


def test_preview_env_still_works(tiny_cfg):
    cfg = tiny_cfg(["action=preview-env", "frames=1"], config_name="data")
    data.validate(cfg)
    assert Path(data.run(cfg)["preview"]).is_file()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["data", "nope"], "atari-head-synth, kitchen-gaze, preview-env"),
        (["data"], "action"),
        (["data", "kitchen-gaze", "n=1"], "n=1"),
        (["data", "kitchen-gaze", "val_fraction=1.5"], "val_fraction=1.5"),
        (["data", "kitchen-gaze", "near_target_fraction=-1"], "near_target_fraction"),
        (["data", "kitchen-gaze", "pitches_deg=[15]"], "pitches_deg"),
        (["data", "kitchen-gaze", "observer.n_fixations=0"], "observer.n_fixations=0"),
        (
            ["data", "kitchen-gaze", "observer_maps=train"],
            "observer_maps='train': must be one of val, all",
        ),
        (["data", "kitchen-gaze", "env.resolution=0"], "env.resolution"),
        (["data", "atari-head-synth", "game=Pong"], "game='Pong'"),
        (["data", "atari-head-synth", "trials=0"], "trials=0"),
        (["data", "atari-head-synth", "frames=x"], "frames='x'"),
        (["data", "atari-head-synth", "as_zip=3"], "as_zip=3"),
    ],
)
def test_bad_arguments_exit_2_with_one_line_and_no_run_dir(argv, needle, capsys, runs_dir):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("gazebench: error:") and "\n" not in err
    assert needle in err
    assert not runs_dir.exists() or not any(runs_dir.rglob("summary.json"))


def test_existing_game_folder_is_one_line_and_leaves_no_run_dir(tmp_path, capsys, runs_dir):
    out = tmp_path / "atari"
    assert cli.main(["data", "atari-head-synth", "trials=1", "frames=2", f"out={out}"]) == 0
    capsys.readouterr()
    # Found while writing (after the run dir exists): the run dir is removed, exit 2. (A
    # second name: in one process, run dirs of the same second and name are one dir.)
    with pytest.raises(SystemExit) as exited:
        cli.main(["data", "atari-head-synth", "trials=1", "frames=2", f"out={out}", "name=again"])
    assert exited.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "overwrite=true" in err and "\n" not in err
    assert len(list((runs_dir / "data").iterdir())) == 1  # only the first, successful run
