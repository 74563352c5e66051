"""The synthetic kitchen-gaze dataset: KitchenSearch views with observer fixations, written in
the SALICON layout so that `SaliconDataset` reads it exactly as it reads the real data.

Views come from *training* layouts only (layout seeds of the env's train range), so a gaze
model trained on them is never shown a test kitchen. Each view is either at a random free
cell, heading and pitch, or (with probability `near_target_fraction`) at a cell from which
the target can be found (the layout's success cells), facing the target at the nearest
reachable pitch, so that about that share of the images shows the target. With two or more
layouts the validation images come from layouts the training images never use.

Every image gets `observers` simulated observers (`KitchenObserver`, each with its own rng
stream), stored as one `gaze` entry per observer in `fixations/<split>/<name>.mat`, and a
precomputed map of all observers' fixations in `maps/<split>/<name>.png`. `kitchen_gaze.csv`
lists each image's layout seed, pose and visible target fraction.

What no real dataset has is kept too: `observer/<split>/<name>.npz` holds the observer's own
fixation density of the image (`density`, summing to 1) and the map its fixations give on
average (`expected_map`, the density blurred as the maps are). Only the val split's by
default (`observer_maps="val"`): they are what the ceiling reads, and at 56 kB a view at 84 px
the train split's would be most of a large set's disk (`"all"` writes both).
`observer_ceiling` scores these
as a model against the sampled fixations: the inter-observer ceiling that a model trained on
the set can approach but, beyond sampling luck, not beat.
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from gazebench.gaze.data import DatasetError
from gazebench.gaze.data.observer import KitchenObserver, make_observer, part_kind_map
from gazebench.gaze.data.salicon import SaliconDataset, write_salicon_sample
from gazebench.gaze.heatmap import blur_density, fixation_heatmap
from gazebench.gaze.metrics import all_metrics
from gazebench.gaze.saliency import itti_koch_saliency_batch

INDEX_FILE = "kitchen_gaze.csv"
OBSERVER_DIR = "observer"
OBSERVER_MAP_SPLITS = {"val": ("val",), "all": ("train", "val")}  # observer_maps= choices
# The ceiling scores the observer's density in the form each metric rewards most (Kuemmerer et
# al. 2018, "Saliency benchmarking made easy"): the density itself for the fixation metrics,
# its blurred form for those comparing maps with the blurred fixation maps.
CEILING_FROM_DENSITY = ("nss", "auc_judd", "auc_borji")
CEILING_FROM_EXPECTED_MAP = ("cc", "kl", "sim")
# What a model trained to reproduce the blurred maps (loss=kl or mse) can reach at best: its
# optimum is the expected map, whose AUC-Judd is below the density's (the blur spreads the
# target's mass onto pixels around it). `ceiling_auc_judd_blurred`; loss=nll has the density
# itself as its optimum.
BLURRED_OPTIMUM = ("auc_judd",)
_INDEX_HEADER = (
    "name",
    "split",
    "layout_seed",
    "cell_i",
    "cell_j",
    "heading",
    "pitch_deg",
    "near_target",
    "target_visible_fraction",
)
# Distinct rng streams per purpose, so adding observers never changes the poses.
_STREAM_LAYOUTS, _STREAM_POSE, _STREAM_OBSERVER = 0, 1, 2


@dataclass
class KitchenGazeResult:
    root: Path
    counts: dict[str, int]
    layout_seeds: dict[str, list[int]]
    target_visible: dict[str, float] = field(default_factory=dict)  # share of images, per split


def split_counts(n: int, val_fraction: float) -> dict[str, int]:
    """Images per split: about val_fraction of n for val, at least one in each."""
    if n < 2:
        raise ValueError(f"n={n}: need at least 2 images (one per split)")
    if not 0.0 < val_fraction < 1.0:
        raise ValueError(f"val_fraction={val_fraction}: must be in (0, 1)")
    n_val = min(n - 1, max(1, round(n * val_fraction)))
    return {"train": n - n_val, "val": n_val}


def _split_layouts(seeds: list[int], val_fraction: float) -> dict[str, list[int]]:
    if len(seeds) == 1:
        return {"train": seeds, "val": seeds}  # one kitchen: the splits share it
    n_val = min(len(seeds) - 1, max(1, round(len(seeds) * val_fraction)))
    return {"train": seeds[: len(seeds) - n_val], "val": seeds[len(seeds) - n_val :]}


def _near_target_pose(layout: Any, rng: np.random.Generator) -> tuple[tuple[int, int], int, float]:
    from gazebench.envs.kitchen.layout import CAMERA_HEIGHT_M, PITCH_LIMIT_DEG, PITCH_STEP_DEG

    cells = np.argwhere(layout.nav.goal)
    cell = tuple(int(v) for v in cells[rng.integers(len(cells))])
    x, y = layout.nav.cell_centre(cell)
    tx, ty, tz = layout.target_centre
    heading = round(math.atan2(ty - y, tx - x) / (math.pi / 4)) % 8
    elevation = math.degrees(math.atan2(tz - CAMERA_HEIGHT_M, math.hypot(tx - x, ty - y)))
    pitch = float(
        np.clip(
            round(elevation / PITCH_STEP_DEG) * PITCH_STEP_DEG, -PITCH_LIMIT_DEG, PITCH_LIMIT_DEG
        )
    )
    return cell, int(heading), pitch


def _random_pose(
    layout: Any, rng: np.random.Generator, pitches_deg: list[float]
) -> tuple[tuple[int, int], int, float]:
    cells = np.argwhere(layout.nav.free)
    cell = tuple(int(v) for v in cells[rng.integers(len(cells))])
    return cell, int(rng.integers(8)), float(pitches_deg[int(rng.integers(len(pitches_deg)))])


def write_kitchen_gaze(
    out_dir: str | os.PathLike,
    observer: KitchenObserver,
    env_kwargs: dict[str, Any],
    *,
    n: int,
    val_fraction: float,
    layouts: int,
    near_target_fraction: float,
    observers: int,
    pitches_deg: list[float],
    seed: int,
    observer_maps: str = "val",
) -> KitchenGazeResult:
    """Render n views of KitchenSearch training layouts and write them with `observers`
    simulated observers each, in the SALICON layout under `out_dir`. Same arguments, same
    files. `env_kwargs` configure the env (resolution, fov_deg, target, complexity...);
    its split and layout_seed are overridden (training layouts, several of them).
    `observer_maps`: the splits whose observer maps are written, "val" or "all"."""
    from gazebench.envs.kitchen import KitchenSearchEnv, seed_range

    root = Path(out_dir)
    images = root / "images"
    if images.is_dir() and any(images.iterdir()):
        raise ValueError(f"{root}: already holds a dataset (images/); choose an empty folder")
    if layouts < 1 or observers < 1:
        raise ValueError(f"layouts={layouts}, observers={observers}: both must be >= 1")
    if not 0.0 <= near_target_fraction <= 1.0:
        raise ValueError(f"near_target_fraction={near_target_fraction}: must be in [0, 1]")
    if not pitches_deg:
        raise ValueError("pitches_deg: must list at least one pitch")
    if observer_maps not in OBSERVER_MAP_SPLITS:
        raise ValueError(
            f"observer_maps={observer_maps!r}: must be one of {', '.join(OBSERVER_MAP_SPLITS)}"
        )
    counts = split_counts(n, val_fraction)
    lo, hi = seed_range("train")
    picked = np.random.default_rng([seed, _STREAM_LAYOUTS]).choice(
        hi - lo, size=layouts, replace=False
    )
    by_split = _split_layouts([int(lo + s) for s in picked], val_fraction)

    env = KitchenSearchEnv(**{**env_kwargs, "split": "train", "layout_seed": None})
    rows, visible = [], {"train": 0, "val": 0}
    try:
        for split in ("train", "val"):
            seeds = by_split[split]
            first = 0 if split == "train" else counts["train"]
            # Image k of a split views layout k mod L; visiting them layout by layout loads
            # each layout once (set_pose depends on nothing else, so the files are the same).
            for k in sorted(range(counts[split]), key=lambda k: (k % len(seeds), k)):
                index = first + k  # the image's rng streams
                layout_seed = seeds[k % len(seeds)]
                if env.layout is None or env.layout.seed != layout_seed:
                    env.reset(seed=seed, options={"layout_seed": layout_seed})
                pose_rng = np.random.default_rng([seed, _STREAM_POSE, index])
                near = bool(pose_rng.random() < near_target_fraction)
                pose = (
                    _near_target_pose(env.layout, pose_rng)
                    if near
                    else _random_pose(env.layout, pose_rng, pitches_deg)
                )
                rgb, info = env.set_pose(*pose)
                mask = info["target_mask"]
                kinds = part_kind_map(env)
                saliency = itti_koch_saliency_batch(rgb[None])[0]
                components, weights = observer.densities(saliency, kinds, mask)
                density = (weights @ components).reshape(saliency.shape)
                fixations = [
                    observer.fixations(
                        rgb,
                        kinds,
                        mask,
                        np.random.default_rng([seed, _STREAM_OBSERVER, index, o]),
                        saliency=saliency,
                    )
                    for o in range(observers)
                ]
                h, w = rgb.shape[:2]
                fmap = fixation_heatmap(
                    np.concatenate(fixations), h, w, observer.blur_sigma_px, normalize="max"
                )
                name = f"kitchen_{split}_{k:06d}"
                write_salicon_sample(
                    root, split, name, rgb, fixations, np.round(fmap * 255).astype(np.uint8)
                )
                if split in OBSERVER_MAP_SPLITS[observer_maps]:
                    _write_observer_maps(root, split, name, density, observer.blur_sigma_px)
                fraction = float(info["visible_fraction"])
                visible[split] += fraction > 0
                cell, heading, pitch = pose
                rows.append(
                    [name, split, layout_seed, *cell, heading, pitch, int(near), f"{fraction:.4f}"]
                )
    finally:
        env.close()
    with (root / INDEX_FILE).open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(_INDEX_HEADER)
        writer.writerows(sorted(rows, key=lambda row: row[0]))  # names sort as split, then k
    return KitchenGazeResult(
        root=root,
        counts=counts,
        layout_seeds=by_split,
        target_visible={s: visible[s] / counts[s] for s in counts},
    )


def _write_observer_maps(
    root: Path, split: str, name: str, density: np.ndarray, blur_sigma_px: float
) -> None:
    folder = root / OBSERVER_DIR / split
    folder.mkdir(parents=True, exist_ok=True)
    np.savez(  # uncompressed: zlib on float maps is slow for the space it saves
        folder / f"{name}.npz",
        density=density.astype(np.float32),
        expected_map=blur_density(density, blur_sigma_px, normalize="max"),
    )


def read_observer_maps(dataset: SaliconDataset) -> tuple[torch.Tensor, torch.Tensor] | None:
    """The observer's (density, expected map) of every image of a SALICON-layout dataset, as
    two (N, 1, R, R) float64 tensors at its resolution (INTER_AREA keeps a density's mass), or
    None where the set has no observer/ folder (real data)."""
    folder = dataset.root / OBSERVER_DIR / dataset.split
    if not folder.is_dir():
        return None
    r = dataset.resolution
    maps: dict[str, list[np.ndarray]] = {"density": [], "expected_map": []}
    for image_path in dataset.image_paths:
        path = folder / f"{image_path.stem}.npz"
        try:
            with np.load(path) as f:
                arrays = {key: np.asarray(f[key], dtype=np.float32) for key in maps}
        except (OSError, ValueError, KeyError) as e:
            raise DatasetError(
                f"{path}: not a readable observer map of {image_path.name} "
                f"(needs {' and '.join(maps)}; {type(e).__name__})"
            ) from e
        for key, m in arrays.items():
            if m.ndim != 2:
                raise DatasetError(f"{path}: {key} has shape {m.shape}, expected (H, W)")
            if m.shape != (r, r):
                m = cv2.resize(m, (r, r), interpolation=cv2.INTER_AREA)
            maps[key].append(m)
    density, expected = (
        torch.from_numpy(np.stack(maps[k])[:, None]).double() for k in ("density", "expected_map")
    )
    return density, expected


def observer_ceiling(
    dataset: SaliconDataset,
    maps: tuple[torch.Tensor, torch.Tensor] | None = None,
    batch_size: int = 32,
) -> dict[str, float]:
    """The synthetic observer's own maps scored against its sampled fixations, as a model is
    scored (`all_metrics`, the same batches and so the same sAUC negatives): keys
    `ceiling_<metric>` for the metrics of CEILING_FROM_DENSITY and CEILING_FROM_EXPECTED_MAP,
    and `ceiling_<metric>_blurred` (BLURRED_OPTIMUM: the best a map-matching loss can do).
    `maps` defaults to `read_observer_maps(dataset)`; without observer maps, {}."""
    maps = read_observer_maps(dataset) if maps is None else maps
    if maps is None:
        return {}
    density, expected = maps
    if len(density) != len(dataset):
        raise ValueError(f"{len(density)} observer maps for {len(dataset)} images")
    sums: dict[str, float] = {}
    counts: dict[str, int] = {}
    for start in range(0, len(dataset), batch_size):
        idx = range(start, min(start + batch_size, len(dataset)))
        _, heatmaps, fixations = (
            torch.stack(t) for t in zip(*(dataset[i] for i in idx), strict=True)
        )
        batch = slice(start, start + len(idx))
        scores = {
            **{
                k: v
                for k, v in all_metrics(density[batch], heatmaps, fixations).items()
                if k in CEILING_FROM_DENSITY
            },
        }
        for k, v in all_metrics(expected[batch], heatmaps, fixations).items():
            if k in CEILING_FROM_EXPECTED_MAP:
                scores[k] = v
            if k in BLURRED_OPTIMUM:
                scores[f"{k}_blurred"] = v
        for k, v in scores.items():  # batch means weighted by batch size, as validation does
            if math.isfinite(v):
                sums[k] = sums.get(k, 0.0) + v * len(idx)
                counts[k] = counts.get(k, 0) + len(idx)
    keys = (
        *CEILING_FROM_DENSITY,
        *CEILING_FROM_EXPECTED_MAP,
        *(f"{k}_blurred" for k in BLURRED_OPTIMUM),
    )
    return {f"ceiling_{k}": sums[k] / counts[k] if counts.get(k) else math.nan for k in keys}


def validate_kitchen_gaze_config(cfg: Any, prefix: str = "") -> None:
    """One-line ConfigErrors for the kitchen-gaze keys under `prefix` ("" or "dataset.generate.")."""
    from omegaconf import OmegaConf

    from gazebench.runtime.errors import ConfigError
    from gazebench.runtime.validate import require_choice, require_int, require_number

    require_int(cfg, f"{prefix}n", minimum=2)
    require_number(
        cfg, f"{prefix}val_fraction", 0.0, 1.0, low_inclusive=False, high_inclusive=False
    )
    require_int(cfg, f"{prefix}layouts", minimum=1)
    require_number(cfg, f"{prefix}near_target_fraction", 0.0, 1.0)
    require_int(cfg, f"{prefix}observers", minimum=1)
    require_choice(cfg, f"{prefix}observer_maps", OBSERVER_MAP_SPLITS)
    pitches = OmegaConf.select(cfg, f"{prefix}pitches_deg")
    from gazebench.envs.kitchen.layout import PITCH_LIMIT_DEG, PITCH_STEP_DEG

    allowed = np.arange(-PITCH_LIMIT_DEG, PITCH_LIMIT_DEG + 1, PITCH_STEP_DEG)
    if (
        not OmegaConf.is_list(pitches)
        or not len(pitches)
        or any(
            isinstance(p, bool) or not isinstance(p, int | float) or p not in allowed
            for p in pitches
        )
    ):
        raise ConfigError(
            f"{prefix}pitches_deg={pitches}: must be a non-empty list of pitches from "
            f"{', '.join(f'{a:g}' for a in allowed)}"
        )
    section = OmegaConf.select(cfg, prefix.rstrip(".")) if prefix else cfg
    make_observer(section.observer, field=f"{prefix}observer")


def kitchen_gaze_from_config(
    section: Any, env_kwargs: dict[str, Any], out_dir: str | os.PathLike, seed: int
) -> KitchenGazeResult:
    """`write_kitchen_gaze` from a config section holding n, val_fraction, layouts,
    near_target_fraction, observers, pitches_deg and an `observer` (a KitchenObserver
    `_target_` node): the `gazebench data kitchen-gaze` keys, also train-gaze's
    `dataset.generate`."""
    return write_kitchen_gaze(
        out_dir,
        make_observer(section.observer),
        env_kwargs,
        n=int(section.n),
        val_fraction=float(section.val_fraction),
        layouts=int(section.layouts),
        near_target_fraction=float(section.near_target_fraction),
        observers=int(section.observers),
        pitches_deg=[float(p) for p in section.pitches_deg],
        seed=int(seed),
        observer_maps=str(section.get("observer_maps", "val")),
    )


__all__ = [
    "CEILING_FROM_DENSITY",
    "CEILING_FROM_EXPECTED_MAP",
    "INDEX_FILE",
    "OBSERVER_DIR",
    "validate_kitchen_gaze_config",
    "KitchenGazeResult",
    "kitchen_gaze_from_config",
    "observer_ceiling",
    "read_observer_maps",
    "split_counts",
    "write_kitchen_gaze",
]
