"""SALICON-format loader on fixtures written here (2017 .mat files with scipy.io.savemat, a
2015 COCO-style json with the json module), and its writer."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io
import torch

from gazebench.gaze.data import DatasetError
from gazebench.gaze.data.salicon import (
    SaliconDataset,
    read_salicon_fixations,
    read_salicon_json,
    write_salicon_sample,
)

H, W, R = 40, 60, 20  # original images 60 x 40, model resolution 20 x 20
FIELDS = [("location", object), ("timestamp", object), ("fixations", object)]


def _save_mat(path: Path, observers: list[np.ndarray], resolution=(H, W)) -> None:
    """A .mat as SALICON ships them: a `gaze` struct array, one entry per observer."""
    gaze = np.zeros((len(observers), 1), dtype=FIELDS)
    for i, fix in enumerate(observers):
        gaze[i, 0] = (fix, np.arange(len(fix), dtype=float)[:, None] * 300, fix)
    contents = {"gaze": gaze, "image": path.stem}
    if resolution is not None:
        contents["resolution"] = np.array([resolution], dtype=float)
    path.parent.mkdir(parents=True, exist_ok=True)
    scipy.io.savemat(path, contents)


def _save_image(path: Path, seed: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    cv2.imwrite(str(path), rng.integers(0, 255, (H, W, 3), dtype=np.uint8))


# 1-based (x, y) fixations of two observers per image
FIXATIONS = {
    "COCO_train_1": [np.array([[15.0, 10.0], [16.0, 11.0]]), np.array([[15.0, 10.0]])],
    "COCO_train_2": [np.array([[50.0, 30.0]]), np.array([[51.0, 31.0], [49.0, 29.0]])],
    "COCO_train_3": [np.array([[30.0, 20.0]]), np.zeros((0, 2))],  # one observer saw nothing
}


@pytest.fixture
def salicon_root(tmp_path: Path) -> Path:
    root = tmp_path / "salicon"
    for i, (name, observers) in enumerate(FIXATIONS.items()):
        _save_image(root / "images" / "train" / f"{name}.jpg", seed=i)
        _save_mat(root / "fixations" / "train" / f"{name}.mat", observers)
    (root / "images" / "val").mkdir(parents=True)
    (root / "fixations" / "val").mkdir(parents=True)
    return root


def _peak(heatmap: torch.Tensor) -> tuple[int, int]:
    idx = int(heatmap[0].argmax())
    return idx // heatmap.shape[-1], idx % heatmap.shape[-1]


def test_items_have_the_promised_shapes_and_ranges(salicon_root):
    ds = SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)
    assert len(ds) == 3
    image, heatmap, fixation_map = ds[0]
    assert (
        image.shape == (3, R, R) and heatmap.shape == (1, R, R) and fixation_map.shape == (1, R, R)
    )
    assert all(t.dtype == torch.float32 for t in (image, heatmap, fixation_map))
    assert 0.0 <= float(image.min()) and float(image.max()) <= 1.0 and float(image.max()) > 0.5
    assert float(heatmap.min()) >= 0.0 and float(heatmap.max()) == pytest.approx(1.0)
    assert set(fixation_map.unique().tolist()) == {0.0, 1.0}


def test_heatmap_peaks_at_the_fixations(salicon_root):
    ds = SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0, use_maps=False)
    _, heatmap, fixation_map = ds[0]
    # (15, 10) 1-based is the pixel centre (14.5, 9.5); scaled by 20/60 and 20/40: (4.8, 4.75).
    row, col = _peak(heatmap)
    assert abs(row - 4) <= 1 and abs(col - 4) <= 1
    assert fixation_map[0, 4, 4] == 1.0
    _, heatmap2, fixation_map2 = ds[1]
    row, col = _peak(heatmap2)  # around (50, 30) 1-based: (16.5, 14.75)
    assert abs(row - 14) <= 1 and abs(col - 16) <= 1
    # centres (49.5, 29.5), (50.5, 30.5), (48.5, 28.5) -> model pixels (16, 14), (16, 15), (16, 14)
    assert fixation_map2[0, 14, 16] == 1.0 and fixation_map2[0, 15, 16] == 1.0
    assert int(fixation_map2.sum()) == 2
    assert heatmap2[0, 2, 2] < 0.01  # far from every fixation


def test_precomputed_maps_are_preferred_when_present(salicon_root):
    spot = np.zeros((H, W), dtype=np.uint8)
    spot[30:36, 2:8] = 255  # bottom left, where nobody fixated
    (salicon_root / "maps" / "train").mkdir(parents=True)
    cv2.imwrite(str(salicon_root / "maps" / "train" / "COCO_train_1.png"), spot)
    with_maps = SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)
    row, col = _peak(with_maps[0][1])
    assert row >= 14 and col <= 3
    without = SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0, use_maps=False)
    row, col = _peak(without[0][1])
    assert abs(row - 4) <= 1 and abs(col - 4) <= 1
    # images without a map fall back to their fixations
    row, col = _peak(with_maps[1][1])
    assert abs(row - 14) <= 1 and abs(col - 16) <= 1


def test_sigma_is_in_pixels_of_the_original_image(salicon_root):
    narrow = SaliconDataset(salicon_root, "train", resolution=R, sigma_px=1.0)[2][1]
    wide = SaliconDataset(salicon_root, "train", resolution=R, sigma_px=6.0)[2][1]
    assert float((wide > 0.5).sum()) > float((narrow > 0.5).sum())


def test_matlab_squeezed_single_observer_and_single_fixation(tmp_path):
    root = tmp_path / "one"
    _save_image(root / "images" / "val" / "a.png", seed=0)
    _save_mat(root / "fixations" / "val" / "a.mat", [np.array([[45.0, 10.0]])], resolution=None)
    _, heatmap, fixation_map = SaliconDataset(root, "val", resolution=R, sigma_px=2.0)[0]
    assert int(fixation_map.sum()) == 1 and fixation_map[0, 4, 14] == 1.0
    assert _peak(heatmap) == (4, 14)


def test_fixations_recorded_at_another_resolution_are_rescaled(tmp_path):
    root = tmp_path / "rescaled"
    _save_image(root / "images" / "train" / "a.png", seed=0)
    # recorded on a 30 x 20 copy: (5, 5) 1-based -> centre (4.5, 4.5) -> (9, 9) in 60 x 40
    _save_mat(root / "fixations" / "train" / "a.mat", [np.array([[5.0, 5.0]])], resolution=(20, 30))
    _, _, fixation_map = SaliconDataset(root, "train", resolution=R, sigma_px=2.0)[0]
    assert fixation_map[0, 4, 3] == 1.0  # (9 * 20/60, 9 * 20/40) = (3, 4.5)


# --- errors: one line naming the file ------------------------------------------------------


def _one_line(err: pytest.ExceptionInfo) -> str:
    message = str(err.value)
    assert "\n" not in message
    return message


def test_missing_folder(salicon_root):
    fixations = salicon_root / "fixations" / "train"
    for f in fixations.iterdir():
        f.unlink()
    fixations.rmdir()
    with pytest.raises(DatasetError) as err:
        SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)
    assert str(fixations) in _one_line(err) and "missing folder" in str(err.value)


def test_image_without_fixations_file(salicon_root):
    (salicon_root / "fixations" / "train" / "COCO_train_2.mat").unlink()
    with pytest.raises(DatasetError) as err:
        SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)
    message = _one_line(err)
    assert "COCO_train_2.jpg" in message and "no fixations file" in message


def test_mat_without_gaze(salicon_root):
    bad = salicon_root / "fixations" / "train" / "COCO_train_3.mat"
    scipy.io.savemat(bad, {"image": "COCO_train_3", "resolution": np.array([[H, W]])})
    with pytest.raises(DatasetError) as err:
        SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)
    message = _one_line(err)
    assert str(bad) in message and "'gaze'" in message


def test_gaze_entry_without_fixations_field(salicon_root):
    bad = salicon_root / "fixations" / "train" / "COCO_train_1.mat"
    scipy.io.savemat(bad, {"gaze": [{"location": np.array([[1.0, 2.0]])}]})
    with pytest.raises(DatasetError, match=r"gaze\(1\) has no 'fixations' field"):
        SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)


def test_a_non_numeric_resolution_is_a_dataset_error_and_an_infinite_one_is_ignored(tmp_path):
    """Found by the fuzz test: `resolution: 'A'` raised numpy's ValueError, and an infinite
    resolution would overflow int()."""
    path = tmp_path / "COCO_train_1.mat"
    fixations = {"gaze": [{"fixations": np.array([[3.0, 4.0]])}]}
    scipy.io.savemat(path, {**fixations, "resolution": "A"})
    with pytest.raises(DatasetError, match="COCO_train_1.mat: resolution is not numeric"):
        read_salicon_fixations(path)
    scipy.io.savemat(path, {**fixations, "resolution": np.array([np.inf, 640.0])})
    observers, resolution = read_salicon_fixations(path)
    assert resolution is None and observers[0].tolist() == [[3.0, 4.0]]


def test_corrupt_mat(salicon_root):
    (salicon_root / "fixations" / "train" / "COCO_train_1.mat").write_bytes(b"not a mat file")
    with pytest.raises(DatasetError, match="COCO_train_1.mat: not a readable .mat file"):
        SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)


def test_empty_split(salicon_root):
    with pytest.raises(DatasetError) as err:
        SaliconDataset(salicon_root, "val", resolution=R, sigma_px=3.0)
    assert _one_line(err) == f"dataset split 'val' under {salicon_root} is empty"


def test_unknown_split(salicon_root):
    with pytest.raises(DatasetError, match="dataset.split='test'"):
        SaliconDataset(salicon_root, "test", resolution=R, sigma_px=3.0)


# --- the 2015 release's COCO-style json --------------------------------------------------------


def _coco_json(observers_by_name: dict[str, list[np.ndarray]], size=(H, W)) -> dict:
    """A json as SALICON 2015 ships it: fixations as 1-based [row, col] per annotation."""
    images, annotations = [], []
    for i, (name, observers) in enumerate(observers_by_name.items()):
        images.append(
            {"id": 100 + i, "file_name": f"{name}.jpg", "height": size[0], "width": size[1]}
        )
        for worker, xy in enumerate(observers):
            rows_cols = [[float(y), float(x)] for x, y in np.asarray(xy).reshape(-1, 2)]
            annotations.append(
                {
                    "id": len(annotations),
                    "image_id": 100 + i,
                    "worker_id": worker,
                    "fixations": rows_cols,
                }
            )
    return {"info": {}, "images": images, "annotations": annotations, "type": "fixations"}


@pytest.fixture
def json_root(tmp_path: Path) -> Path:
    """The train images of `salicon_root`, with their fixations in fixations_train2014.json."""
    root = tmp_path / "salicon2015"
    for i, name in enumerate(FIXATIONS):
        _save_image(root / "images" / "train" / f"{name}.jpg", seed=i)
    (root / "fixations_train2014.json").write_text(json.dumps(_coco_json(FIXATIONS)))
    return root


def test_json_reads_as_the_mat_files_do(json_root, salicon_root):
    from_json = SaliconDataset(json_root, "train", resolution=R, sigma_px=3.0)
    from_mat = SaliconDataset(salicon_root, "train", resolution=R, sigma_px=3.0)
    assert len(from_json) == len(from_mat) == 3
    for i in range(3):
        for a, b in zip(from_json[i], from_mat[i], strict=True):
            torch.testing.assert_close(a, b)
    # [row, col] = [10, 15] is (x, y) = (15, 10): the fixation lands where the .mat's does.
    observers, size = read_salicon_json(json_root / "fixations_train2014.json")["COCO_train_1.jpg"]
    np.testing.assert_array_equal(observers[0], [[15.0, 10.0], [16.0, 11.0]])
    assert size == (H, W)
    _, heatmap, fixation_map = from_json[1]
    row, col = _peak(heatmap)
    assert abs(row - 14) <= 1 and abs(col - 16) <= 1 and fixation_map[0, 14, 16] == 1.0


def test_json_size_rescales_and_plain_name_is_found(tmp_path):
    root = tmp_path / "plain"
    _save_image(root / "images" / "val" / "a.png", seed=0)
    (root / "fixations").mkdir()
    doc = _coco_json({"a": [np.array([[5.0, 5.0]])]}, size=(20, 30))
    doc["images"][0]["file_name"] = "a.png"
    (root / "fixations" / "val.json").write_text(json.dumps(doc))
    _, _, fixation_map = SaliconDataset(root, "val", resolution=R, sigma_px=2.0)[0]
    assert fixation_map[0, 4, 3] == 1.0  # as for a .mat recorded at 30 x 20


@pytest.mark.parametrize(
    ("corrupt", "needle"),
    [
        (
            lambda d: d["annotations"][2]["fixations"].__setitem__(0, [3.0]),
            r"annotations\[2\]\.fixations\[0\]=\[3\.0\]",
        ),
        (
            lambda d: d["annotations"][1]["fixations"].__setitem__(0, ["a", 2]),
            r"annotations\[1\]\.fixations\[0\]",
        ),
        (
            lambda d: d["annotations"][0].__setitem__("fixations", 7),
            r"annotations\[0\]\.fixations is int",
        ),
        (
            lambda d: d["annotations"][3].__setitem__("image_id", 999),
            r"annotations\[3\]: image_id 999 is not in 'images'",
        ),
        (lambda d: d["annotations"][0].pop("image_id"), r"annotations\[0\] needs 'image_id'"),
        (lambda d: d["images"][1].__setitem__("width", -4), r"images\[1\]\.width=-4"),
        (lambda d: d["images"][2].__setitem__("id", 100), r"images\[2\]: id 100 is listed twice"),
        (lambda d: d.pop("annotations"), "no 'annotations' list"),
    ],
)
def test_corrupt_json_entries_name_the_file_and_entry(json_root, corrupt, needle):
    path = json_root / "fixations_train2014.json"
    doc = json.loads(path.read_text())
    corrupt(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(DatasetError, match=needle) as err:
        SaliconDataset(json_root, "train", resolution=R, sigma_px=3.0)
    assert str(path) in _one_line(err)


def test_unreadable_json_and_an_image_it_does_not_list(json_root):
    path = json_root / "fixations_train2014.json"
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # cut off mid-file
    with pytest.raises(DatasetError, match=r"not a readable json file \(line 1") as err:
        SaliconDataset(json_root, "train", resolution=R, sigma_px=3.0)
    assert str(path) in _one_line(err)
    path.write_text(text)
    _save_image(json_root / "images" / "train" / "COCO_train_9.jpg", seed=9)
    with pytest.raises(DatasetError) as err:
        SaliconDataset(json_root, "train", resolution=R, sigma_px=3.0)
    message = _one_line(err)
    assert "COCO_train_9.jpg" in message and str(path) in message


def test_missing_fixations_names_both_forms(tmp_path):
    root = tmp_path / "bare"
    _save_image(root / "images" / "train" / "a.png", seed=0)
    with pytest.raises(DatasetError) as err:
        SaliconDataset(root, "train", resolution=R, sigma_px=3.0)
    message = _one_line(err)
    assert str(root / "fixations" / "train") in message and "fixations_train2014.json" in message


# --- writer ---------------------------------------------------------------------------------


def test_writer_output_reads_back_through_the_loader(tmp_path):
    root = tmp_path / "kitchen_gaze"
    image = np.full((H, W, 3), 40, dtype=np.uint8)
    image[:, :, 0] = 200  # red, to check the channel order survives
    fixations = [np.array([[14.2, 9.7], [44.0, 30.0]]), np.array([[14.9, 9.1]])]  # 0-based
    path = write_salicon_sample(root, "train", "view_0000", image, fixations)
    assert path == root / "images" / "train" / "view_0000.png"
    mat = scipy.io.loadmat(root / "fixations" / "train" / "view_0000.mat", simplify_cells=True)
    np.testing.assert_array_equal(mat["gaze"][0]["fixations"], [[15.0, 10.0], [45.0, 31.0]])
    np.testing.assert_array_equal(mat["resolution"], [H, W])
    rgb, heatmap, fixation_map = SaliconDataset(root, "train", resolution=R, sigma_px=2.0)[0]
    assert float(rgb[0].mean()) > 0.7 and float(rgb[2].mean()) < 0.2
    # pixel (14, 9) -> centre (14.5, 9.5) -> (4.83, 4.75); pixel (44, 30) -> (14.83, 15.25)
    assert fixation_map[0, 4, 4] == 1.0 and fixation_map[0, 15, 14] == 1.0
    assert int(fixation_map.sum()) == 2
    assert _peak(heatmap) == (4, 4)  # two observers there, one at the other spot


def test_writer_writes_maps_and_the_loader_prefers_them(tmp_path):
    root = tmp_path / "with_map"
    fmap = np.zeros((H, W), dtype=np.uint8)
    fmap[36:40, 56:60] = 255
    write_salicon_sample(
        root, "val", "v", np.zeros((H, W, 3), np.uint8), [np.array([[5.0, 5.0]])], map_uint8=fmap
    )
    _, heatmap, _ = SaliconDataset(root, "val", resolution=R, sigma_px=2.0)[0]
    assert _peak(heatmap)[0] >= 18 and _peak(heatmap)[1] >= 18
    with pytest.raises(ValueError, match="map_uint8"):
        write_salicon_sample(
            root, "val", "w", np.zeros((H, W, 3), np.uint8), [], np.zeros((2, 2), np.uint8)
        )
