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
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gazebench.gaze.data.observer import KitchenObserver, make_observer, part_kind_map
from gazebench.gaze.data.salicon import write_salicon_sample
from gazebench.gaze.heatmap import fixation_heatmap
from gazebench.gaze.saliency import itti_koch_saliency_batch

INDEX_FILE = "kitchen_gaze.csv"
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
) -> KitchenGazeResult:
    """Render n views of KitchenSearch training layouts and write them with `observers`
    simulated observers each, in the SALICON layout under `out_dir`. Same arguments, same
    files. `env_kwargs` configure the env (resolution, fov_deg, target, complexity...);
    its split and layout_seed are overridden (training layouts, several of them)."""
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
    counts = split_counts(n, val_fraction)
    lo, hi = seed_range("train")
    picked = np.random.default_rng([seed, _STREAM_LAYOUTS]).choice(
        hi - lo, size=layouts, replace=False
    )
    by_split = _split_layouts([int(lo + s) for s in picked], val_fraction)

    env = KitchenSearchEnv(**{**env_kwargs, "split": "train", "layout_seed": None})
    rows, visible = [], {"train": 0, "val": 0}
    index = 0
    try:
        for split in ("train", "val"):
            seeds = by_split[split]
            for k in range(counts[split]):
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
                fraction = float(info["visible_fraction"])
                visible[split] += fraction > 0
                cell, heading, pitch = pose
                rows.append(
                    [name, split, layout_seed, *cell, heading, pitch, int(near), f"{fraction:.4f}"]
                )
                index += 1
    finally:
        env.close()
    with (root / INDEX_FILE).open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(_INDEX_HEADER)
        writer.writerows(rows)
    return KitchenGazeResult(
        root=root,
        counts=counts,
        layout_seeds=by_split,
        target_visible={s: visible[s] / counts[s] for s in counts},
    )


def validate_kitchen_gaze_config(cfg: Any, prefix: str = "") -> None:
    """One-line ConfigErrors for the kitchen-gaze keys under `prefix` ("" or "dataset.generate.")."""
    from omegaconf import OmegaConf

    from gazebench.runtime.errors import ConfigError
    from gazebench.runtime.validate import require_int, require_number

    require_int(cfg, f"{prefix}n", minimum=2)
    require_number(
        cfg, f"{prefix}val_fraction", 0.0, 1.0, low_inclusive=False, high_inclusive=False
    )
    require_int(cfg, f"{prefix}layouts", minimum=1)
    require_number(cfg, f"{prefix}near_target_fraction", 0.0, 1.0)
    require_int(cfg, f"{prefix}observers", minimum=1)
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
    )


__all__ = [
    "INDEX_FILE",
    "validate_kitchen_gaze_config",
    "KitchenGazeResult",
    "kitchen_gaze_from_config",
    "split_counts",
    "write_kitchen_gaze",
]
