"""What each pixel of a KitchenSearch view shows, as a part kind: the privileged map that the
synthetic observer (gazebench.gaze.data.observer) and `with_segmentation` envs use.

The map is (H, W) int8 codes into `PART_KINDS` (`NO_PART` = -1 for nothing), rendered by
`part_kind_map(env)` from the env's own segmentation pass.
"""

from __future__ import annotations

from typing import Any

import numpy as np

# Every `Part.kind` a KitchenSearch layout uses (gazebench.envs.kitchen.layout).
PART_KINDS = (
    "floor",
    "ceiling",
    "wall",
    "counter",
    "cabinet",
    "island",
    "stove",
    "sink",
    "fridge",
    "appliance",
    "table",
    "chair",
    "occluder",
    "obstacle",
    "distractor",
    "target",
)
NO_PART = -1
KIND_CODE = {kind: code for code, kind in enumerate(PART_KINDS)}


def part_kind_map(env: Any) -> np.ndarray:
    """(H, W) int8 codes into PART_KINDS of what each pixel of the env's current view shows.

    One segmentation render through the env's own renderer (no new GL context); call it
    after `reset`/`step`/`set_pose`, before the camera moves again.
    """
    base = getattr(env, "unwrapped", env)
    renderer, layout = base.renderer, base.layout
    geom = renderer.segmentation()
    # The renderer's slot map (geom id of each layout part) is the one record of which
    # pooled geom shows which part; it is rebuilt on every layout load.
    geom_ids = renderer.part_geom_ids
    try:
        codes = [KIND_CODE[part.kind] for part in layout.parts]
    except KeyError as e:
        raise ValueError(
            f"part kind {e.args[0]!r} has no observer code; known: {', '.join(PART_KINDS)}"
        ) from None
    lookup = np.full(int(renderer.model.ngeom) + 1, NO_PART, dtype=np.int8)
    lookup[geom_ids + 1] = codes  # shifted by one so the background (-1) indexes slot 0
    return lookup[geom + 1]


__all__ = ["KIND_CODE", "NO_PART", "PART_KINDS", "part_kind_map"]
