"""Loader and writer for fixation datasets in the SALICON layout (Jiang et al., CVPR 2015).

Layout of `root` (split is `train` or `val`):

    images/<split>/<name>.jpg|.jpeg|.png       the images
    fixations/<split>/<name>.mat               one per image (MATLAB, read with scipy.io), or
    fixations_<split>2014.json                 one for the split (the 2015 release's json), or
    fixations/<split>.json                     the same json under a plain name
    maps/<split>/<name>.png                    optional precomputed fixation maps (grayscale)

Each .mat holds a struct array `gaze`, one entry per observer, with fields `location` (raw
gaze samples), `timestamp` and `fixations`, points as (x, y) rows in 1-based pixel
coordinates of the image; the SALICON 2017 release adds top-level `image` (the name) and
`resolution` ([height, width]). The loader reads `fixations`.

The SALICON 2015 release ships its fixations COCO-style instead: a json with `images`
(`id`, `file_name`, `width`, `height`) and `annotations`, one per observer and image, with
`image_id` and `fixations`, a list of 1-based [row, col] points, i.e. (y, x). Where a split
has a fixations/<split>/ folder it is read; otherwise the first json of the list above.

Target heatmaps are made as the seed describes: a zero map, the fixations marked, a Gaussian
blur (sigma in pixels of the original image), a normalisation; then resized to the model's
resolution. A precomputed map is used instead where one exists (`use_maps`). The synthetic
kitchen-gaze dataset is written in this layout by `write_salicon_sample`, so real and
synthetic data share this one reader.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import cv2
import numpy as np
import scipy.io
import torch
from torch.utils.data import Dataset

from gazebench.gaze.data import DatasetError
from gazebench.gaze.heatmap import fixation_heatmap, rescale_points

SPLITS = ("train", "val")
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png")
FIXATION_FIELD = "fixations"
# Where a split's 2015-style json may lie, relative to the root, in the order looked for.
JSON_FILES = ("fixations_{split}2014.json", "fixations/{split}.json")


def _check_split(split: str) -> None:
    if split not in SPLITS:
        raise DatasetError(f"dataset.split={split!r}: must be one of {', '.join(SPLITS)}")


def _cells(value: object) -> list[object]:
    """A MATLAB struct array or cell array, as `loadmat(simplify_cells=True)` gives it, to a
    list of its entries (one struct comes back bare, several as a list or object array)."""
    if isinstance(value, dict):
        return [value]
    if isinstance(value, np.ndarray) and value.dtype == object:
        return [v for v in value.ravel()]
    if isinstance(value, (list, tuple)):
        return list(value)
    return [value]


def read_salicon_fixations(
    path: str | os.PathLike,
) -> tuple[list[np.ndarray], tuple[int, int] | None]:
    """Fixations per observer from a SALICON .mat: a list of (N, 2) float arrays of 1-based
    (x, y), and the file's `resolution` (height, width) when it has one."""
    path = Path(path)
    try:
        mat = scipy.io.loadmat(path, simplify_cells=True)
    except Exception as e:  # scipy raises ValueError, TypeError, OSError... on a bad file
        raise DatasetError(f"{path}: not a readable .mat file ({type(e).__name__})") from e
    if "gaze" not in mat:
        keys = ", ".join(k for k in mat if not k.startswith("__")) or "none"
        raise DatasetError(f"{path}: no 'gaze' struct array (top-level fields: {keys})")
    observers: list[np.ndarray] = []
    for i, entry in enumerate(_cells(mat["gaze"])):
        if not isinstance(entry, dict) or FIXATION_FIELD not in entry:
            raise DatasetError(f"{path}: gaze({i + 1}) has no '{FIXATION_FIELD}' field")
        try:
            points = np.asarray(entry[FIXATION_FIELD], dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise DatasetError(f"{path}: gaze({i + 1}).{FIXATION_FIELD} is not numeric") from e
        if points.size % 2:
            raise DatasetError(
                f"{path}: gaze({i + 1}).{FIXATION_FIELD} has shape {points.shape}, expected N x 2"
            )
        # MATLAB squeezes a single fixation to a 2-vector; N x 2 rows otherwise.
        observers.append(points.reshape(-1, 2))
    resolution = None
    if "resolution" in mat:
        try:
            res = np.asarray(mat["resolution"], dtype=np.float64).ravel()
        except (TypeError, ValueError) as e:
            raise DatasetError(
                f"{path}: resolution is not numeric (expected [height, width])"
            ) from e
        if res.size == 2 and np.all(np.isfinite(res)) and np.all(res > 0):
            resolution = (int(res[0]), int(res[1]))
    return observers, resolution


def _json_size(path: Path, where: str, entry: dict) -> tuple[int, int] | None:
    """(height, width) of a json `images` entry, None where it gives none."""
    if entry.get("width") is None and entry.get("height") is None:
        return None
    size = []
    for key in ("height", "width"):
        value = entry.get(key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not value > 0:
            raise DatasetError(f"{path}: {where}.{key}={value!r}, expected a positive number")
        size.append(int(value))
    return size[0], size[1]


def _json_points(path: Path, where: str, fixations: object) -> np.ndarray:
    """A json annotation's [[row, col], ...] (1-based) as (N, 2) float (x, y), 1-based."""
    if not isinstance(fixations, list):
        raise DatasetError(
            f"{path}: {where}.fixations is {type(fixations).__name__}, expected a list of "
            "[row, col]"
        )
    points = np.zeros((len(fixations), 2), dtype=np.float64)
    for k, point in enumerate(fixations):
        if (
            not isinstance(point, list | tuple)
            or len(point) != 2
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in point)
            or not all(math.isfinite(v) for v in point)
        ):
            raise DatasetError(
                f"{path}: {where}.fixations[{k}]={point!r}, expected [row, col] (two numbers)"
            )
        points[k] = (point[1], point[0])  # [row, col] -> (x, y)
    return points


def read_salicon_json(
    path: str | os.PathLike,
) -> dict[str, tuple[list[np.ndarray], tuple[int, int] | None]]:
    """Fixations per image from a SALICON 2015 json: {file_name: (observers, size)}, each
    observer an (N, 2) float array of 1-based (x, y), as `read_salicon_fixations` gives them,
    and size the image's (height, width) as the json records it (None where it has none).
    An image without annotations has no observers."""
    path = Path(path)
    try:
        with path.open(encoding="utf-8") as f:
            data = json.load(f)
    except json.JSONDecodeError as e:
        raise DatasetError(f"{path}: not a readable json file (line {e.lineno}: {e.msg})") from e
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{path}: not a readable json file ({type(e).__name__})") from e
    for key in ("images", "annotations"):
        if not isinstance(data, dict) or not isinstance(data.get(key), list):
            raise DatasetError(f"{path}: no '{key}' list at the top level (COCO-style json)")
    by_id: dict[object, str] = {}
    out: dict[str, tuple[list[np.ndarray], tuple[int, int] | None]] = {}
    for i, entry in enumerate(data["images"]):
        where = f"images[{i}]"
        if not isinstance(entry, dict) or "id" not in entry or "file_name" not in entry:
            raise DatasetError(f"{path}: {where} needs 'id' and 'file_name'")
        name, image_id = entry["file_name"], entry["id"]
        if not isinstance(name, str) or not name or isinstance(image_id, list | dict):
            raise DatasetError(
                f"{path}: {where} has file_name={name!r}, id={image_id!r}: need a name and an id"
            )
        if image_id in by_id:
            raise DatasetError(f"{path}: {where}: id {image_id!r} is listed twice")
        if Path(name).name in out:
            raise DatasetError(f"{path}: {where}: file_name {name!r} is listed twice")
        by_id[image_id] = Path(name).name
        out[Path(name).name] = ([], _json_size(path, where, entry))
    for j, entry in enumerate(data["annotations"]):
        where = f"annotations[{j}]"
        if not isinstance(entry, dict) or FIXATION_FIELD not in entry or "image_id" not in entry:
            raise DatasetError(f"{path}: {where} needs 'image_id' and '{FIXATION_FIELD}'")
        image_id = entry["image_id"]
        if isinstance(image_id, list | dict) or image_id not in by_id:
            raise DatasetError(f"{path}: {where}: image_id {image_id!r} is not in 'images'")
        out[by_id[image_id]][0].append(_json_points(path, where, entry[FIXATION_FIELD]))
    return out


def _read_image_rgb(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f"{path}: not a readable image")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def _resize(image: np.ndarray, resolution: int) -> np.ndarray:
    if image.shape[:2] == (resolution, resolution):
        return image
    # INTER_AREA averages the source pixels a target pixel covers, so maps keep their mass.
    return cv2.resize(image, (resolution, resolution), interpolation=cv2.INTER_AREA)


def _max_normalise(m: np.ndarray) -> np.ndarray:
    peak = float(m.max()) if m.size else 0.0
    return (m / peak).astype(np.float32) if peak > 0 else np.zeros_like(m, dtype=np.float32)


class SaliconDataset(Dataset):
    """Images with fixation heatmaps from a SALICON-layout folder, as a torch Dataset.

    Item i is (image, heatmap, fixation_map), float32 tensors of shapes (3, R, R), (1, R, R),
    (1, R, R) with R = `resolution`: the image in [0, 1] (resized, aspect not kept), the
    heatmap max-normalised to [0, 1], and a binary map of the pixels holding a fixation of any
    observer (for NSS and AUC-Judd). `sigma_px` is the blur in pixels of the original image.

    Every .mat (or the split's json) is read when the dataset is built, so a bad file stops
    before training starts; images and maps are read per item.
    """

    def __init__(
        self,
        root: str | os.PathLike,
        split: str = "train",
        *,
        resolution: int,
        sigma_px: float,
        use_maps: bool = True,
    ) -> None:
        _check_split(split)
        if resolution <= 0 or sigma_px < 0:
            raise DatasetError(
                f"resolution={resolution}, sigma_px={sigma_px}: need resolution > 0, sigma_px >= 0"
            )
        self.root, self.split = Path(root), split
        self.resolution, self.sigma_px, self.use_maps = int(resolution), float(sigma_px), use_maps
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: dataset root is not a folder")
        image_dir = self.root / "images" / split
        fixation_dir = self.root / "fixations" / split
        json_path = next(
            (
                self.root / name.format(split=split)
                for name in JSON_FILES
                if (self.root / name.format(split=split)).is_file()
            ),
            None,
        )
        if not image_dir.is_dir():
            raise DatasetError(f"{image_dir}: missing folder (SALICON layout needs it)")
        if not fixation_dir.is_dir() and json_path is None:
            jsons = " or ".join(name.format(split=split) for name in JSON_FILES)
            raise DatasetError(
                f"{fixation_dir}: missing folder (SALICON layout needs it, or a {jsons} file)"
            )
        map_dir = self.root / "maps" / split
        self.image_paths = sorted(
            p for p in image_dir.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES
        )
        if not self.image_paths:
            raise DatasetError(f"dataset split '{split}' under {self.root} is empty")
        annotations = None if fixation_dir.is_dir() else read_salicon_json(json_path)
        self.fixations: list[list[np.ndarray]] = []
        self.mat_resolutions: list[tuple[int, int] | None] = []  # as the fixations record it
        self.map_paths: list[Path | None] = []
        for image_path in self.image_paths:
            if annotations is None:
                mat_path = fixation_dir / f"{image_path.stem}.mat"
                if not mat_path.is_file():
                    raise DatasetError(f"{image_path}: no fixations file {mat_path}")
                observers, mat_resolution = read_salicon_fixations(mat_path)
            elif image_path.name in annotations:
                observers, mat_resolution = annotations[image_path.name]
            else:
                raise DatasetError(f"{image_path}: no entry in 'images' of {json_path}")
            self.fixations.append(observers)
            self.mat_resolutions.append(mat_resolution)
            map_path = map_dir / f"{image_path.stem}.png"
            self.map_paths.append(map_path if use_maps and map_path.is_file() else None)

    def __len__(self) -> int:
        return len(self.image_paths)

    def fixation_points(self, i: int, height: int, width: int) -> np.ndarray:
        """All observers' fixations of item i as (N, 2) x, y continuous pixel coordinates of
        an image `height` x `width` (0-based, a pixel's centre at +0.5)."""
        observers = self.fixations[i]
        points = np.concatenate(observers) if observers else np.zeros((0, 2))
        points = points - 0.5  # 1-based pixel index -> that pixel's centre, 0-based
        src = self.mat_resolutions[i]
        if src is not None and src != (height, width):
            # Fixations recorded on a differently sized copy of the image.
            points = rescale_points(points, (src[1], src[0]), (width, height))
        return np.asarray(points, dtype=np.float64)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        r = self.resolution
        image = _read_image_rgb(self.image_paths[i])
        h, w = image.shape[:2]
        points = self.fixation_points(i, h, w)
        if self.map_paths[i] is not None:
            raw = cv2.imread(str(self.map_paths[i]), cv2.IMREAD_GRAYSCALE)
            if raw is None:
                raise DatasetError(f"{self.map_paths[i]}: not a readable map image")
            heat = raw.astype(np.float32)
        else:
            heat = fixation_heatmap(points, h, w, self.sigma_px, normalize="max")
        # Resizing moves the peak off 1, so normalise again at the model's resolution.
        heat = _max_normalise(_resize(heat, r))
        fixation_map = np.zeros((r, r), dtype=np.float32)
        if len(points):
            scaled = rescale_points(points, (w, h), (r, r))
            col, row = np.floor(scaled[:, 0]).astype(int), np.floor(scaled[:, 1]).astype(int)
            inside = (col >= 0) & (col < r) & (row >= 0) & (row < r)
            fixation_map[row[inside], col[inside]] = 1.0
        rgb = _resize(image, r).astype(np.float32) / 255.0
        return (
            torch.from_numpy(np.ascontiguousarray(rgb.transpose(2, 0, 1))),
            torch.from_numpy(heat)[None],
            torch.from_numpy(fixation_map)[None],
        )


def write_salicon_sample(
    root: str | os.PathLike,
    split: str,
    name: str,
    image_uint8: np.ndarray,
    fixations_per_observer: list[np.ndarray],
    map_uint8: np.ndarray | None = None,
) -> Path:
    """Write one image in the SALICON layout; returns the image's path.

    image_uint8: (H, W, 3) RGB. fixations_per_observer: one (N, 2) array of x, y per
    observer in 0-based pixel coordinates of the image (continuous values are floored to
    their pixel); they are stored 1-based, as SALICON does, in `fixations` and `location`
    (a synthetic observer has no raw gaze track), with ordinal timestamps 1..N. map_uint8:
    an optional (H, W) precomputed fixation map, written to maps/<split>/<name>.png.
    """
    _check_split(split)
    image = np.asarray(image_uint8)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image_uint8 must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    h, w = image.shape[:2]
    root = Path(root)
    entries = np.zeros(
        (len(fixations_per_observer), 1),
        dtype=[(k, object) for k in ("location", "timestamp", "fixations")],
    )
    for i, points in enumerate(fixations_per_observer):
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        one_based = np.floor(pts).astype(np.float64) + 1.0
        entries[i, 0] = (
            one_based,
            np.arange(1, len(pts) + 1, dtype=np.float64)[:, None],
            one_based,
        )
    paths = {sub: root / sub / split for sub in ("images", "fixations", "maps")}
    for sub in ("images", "fixations"):
        paths[sub].mkdir(parents=True, exist_ok=True)
    image_path = paths["images"] / f"{name}.png"
    if not cv2.imwrite(str(image_path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
        raise OSError(f"{image_path}: could not write the image")
    scipy.io.savemat(
        paths["fixations"] / f"{name}.mat",
        {"image": name, "resolution": np.array([[h, w]], dtype=np.float64), "gaze": entries},
    )
    if map_uint8 is not None:
        fmap = np.asarray(map_uint8)
        if fmap.dtype != np.uint8 or fmap.shape != (h, w):
            raise ValueError(f"map_uint8 must be ({h}, {w}) uint8, got {fmap.shape} {fmap.dtype}")
        paths["maps"].mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(paths["maps"] / f"{name}.png"), fmap):
            raise OSError(f"{paths['maps'] / name}.png: could not write the map")
    return image_path


__all__ = [
    "JSON_FILES",
    "SPLITS",
    "SaliconDataset",
    "read_salicon_fixations",
    "read_salicon_json",
    "write_salicon_sample",
]
