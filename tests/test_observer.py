"""The synthetic KitchenSearch observer: seeded, target-seeking, context-guided, and fed by the
env's own segmentation."""

from __future__ import annotations

import numpy as np
import pytest

from gazebench.gaze.data.kitchen_gaze import _near_target_pose, _random_pose
from gazebench.gaze.data.observer import (
    KIND_CODE,
    NO_PART,
    PART_KINDS,
    KitchenObserver,
    make_observer,
    part_kind_map,
)
from gazebench.runtime.errors import ConfigError

R = 32
CONTEXT_KINDS = ("counter", "island", "cabinet")


@pytest.fixture(scope="module")
def observer() -> KitchenObserver:
    return make_observer(None, seed=0)  # the values of conf/observer/kitchen.yaml


@pytest.fixture(scope="module")
def views():
    """Frames of two training layouts from a real env: (rgb, part kinds, target mask) each,
    at poses facing the target and at random poses."""
    from gazebench.envs.kitchen import KitchenSearchEnv

    env = KitchenSearchEnv(resolution=R)
    near, random, seg_masks = [], [], []
    try:
        for layout_seed in (11, 12):
            env.reset(seed=0, options={"layout_seed": layout_seed})
            rng = np.random.default_rng(layout_seed)
            for _ in range(6):
                rgb, info = env.set_pose(*_near_target_pose(env.layout, rng))
                near.append((rgb, part_kind_map(env), info["target_mask"]))
                seg_masks.append(env.renderer.segmentation_mask())
            for _ in range(10):
                rgb, info = env.set_pose(*_random_pose(env.layout, rng, [-30.0, 0.0]))
                random.append((rgb, part_kind_map(env), info["target_mask"]))
    finally:
        env.close()
    return near, random, seg_masks


def _share_on(points: np.ndarray, mask: np.ndarray) -> float:
    col = np.clip(points[:, 0].astype(int), 0, mask.shape[1] - 1)
    row = np.clip(points[:, 1].astype(int), 0, mask.shape[0] - 1)
    return float(mask[row, col].mean())


def test_part_kind_map_matches_the_renderer_segmentation(views):
    near, _, seg_masks = views
    for (_, kinds, _), seg_mask in zip(near, seg_masks, strict=True):
        assert kinds.dtype == np.int8 and kinds.shape == (R, R)
        assert set(np.unique(kinds)) <= {NO_PART, *range(len(PART_KINDS))}
        # The segmentation pass's target pixels are exactly those of code "target".
        np.testing.assert_array_equal(kinds == KIND_CODE["target"], seg_mask)


def test_same_seed_same_fixations_and_heatmaps(observer, views):
    rgb, kinds, mask = views[0][0]
    a = observer.fixations(rgb, kinds, mask, np.random.default_rng(5))
    b = observer.fixations(rgb, kinds, mask, np.random.default_rng(5))
    c = observer.fixations(rgb, kinds, mask, np.random.default_rng(6))
    assert a.shape == (observer.n_fixations, 2)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    # The observer's own stream: two observers built with one seed draw the same.
    one, two = make_observer(None, seed=9), make_observer(None, seed=9)
    np.testing.assert_array_equal(one.heatmap(rgb, kinds, mask), two.heatmap(rgb, kinds, mask))


def test_batched_heatmaps_are_deterministic_maps_in_unit_range(observer, views):
    near, random, _ = views
    frames = np.stack([v[0] for v in near[:3] + random[:3]])
    kinds = np.stack([v[1] for v in near[:3] + random[:3]])
    masks = np.stack([v[2] for v in near[:3] + random[:3]])
    maps = observer.heatmaps(frames, kinds, masks, np.random.default_rng(1))
    again = observer.heatmaps(frames, kinds, masks, np.random.default_rng(1))
    assert maps.shape == (6, 1, R, R) and maps.dtype == np.float32
    np.testing.assert_array_equal(maps, again)
    assert maps.min() >= 0.0 and np.allclose(maps.max(axis=(1, 2, 3)), 1.0)
    # Without a part-kind map (a PPO loop without segmentations) it still works.
    plain = observer.heatmaps(frames, None, masks, np.random.default_rng(1))
    assert plain.shape == maps.shape and np.isfinite(plain).all()


def test_target_visible_frames_put_most_fixations_on_the_target(observer, views):
    near, _, _ = views
    visible = [v for v in near if v[2].sum() >= 4]
    assert len(visible) >= 4, "facing poses should show the target"
    shares = [
        _share_on(observer.fixations(rgb, kinds, mask, np.random.default_rng(k)), mask)
        for k, (rgb, kinds, mask) in enumerate(visible)
    ]
    # The target covers a few percent of the frame but draws most of the fixations.
    assert np.mean(shares) > 0.5
    assert np.mean([v[2].mean() for v in visible]) < 0.2


def test_countertops_over_floor(observer, views):
    near, random, _ = views
    counters = [KIND_CODE[k] for k in CONTEXT_KINDS]
    on_context, on_floor = [], []
    for k, (rgb, kinds, mask) in enumerate(near + random):
        if mask.any() or not np.isin(kinds, counters).any():
            continue  # context guidance matters while the target is out of view
        pts = observer.fixations(rgb, kinds, mask, np.random.default_rng(100 + k))
        on_context.append(_share_on(pts, np.isin(kinds, counters)))
        on_floor.append(_share_on(pts, kinds == KIND_CODE["floor"]))
    assert len(on_context) >= 3
    assert np.mean(on_context) > 2 * np.mean(on_floor)


def test_context_component_on_a_hand_made_frame():
    """Top half countertop, bottom half floor, a blank image: with only context and centre
    components, fixations go to the countertop by the configured share."""
    obs = KitchenObserver(
        weights={"target": 0.0, "context": 0.75, "salient": 0.0, "centre": 0.25},
        n_fixations=4000,
        blur_sigma_px=1.0,
        context_kinds={"counter": 1.0},
        salient_kinds=[],
        centre_sigma=0.25,
    )
    kinds = np.full((R, R), KIND_CODE["floor"], dtype=np.int8)
    kinds[: R // 2] = KIND_CODE["counter"]
    pts = obs.fixations(np.full((R, R, 3), 128, np.uint8), kinds, None, np.random.default_rng(0))
    top = float((pts[:, 1] < R // 2).mean())
    assert top == pytest.approx(0.75 + 0.25 * 0.5, abs=0.03)  # the centre bias splits evenly


def test_raw_geom_ids_are_refused(observer):
    frames = np.zeros((1, R, R, 3), np.uint8)
    with pytest.raises(ValueError, match="part_kind_map"):
        observer.heatmaps(frames, np.full((1, R, R), 300, np.int32), None)


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ({"n_fixations": 0}, "observer.n_fixations=0"),
        ({"weights": {"target": 1.0}}, "observer.weights"),
        ({"context_kinds": {"sofa": 1.0}}, "unknown part kind 'sofa'"),
    ],
)
def test_bad_observer_config_is_one_line(override, needle):
    from omegaconf import OmegaConf

    from gazebench.cli import CONF_DIR

    base = OmegaConf.load(CONF_DIR / "observer" / "kitchen.yaml")
    base.seed = 0
    cfg = OmegaConf.merge(base, override)
    if "weights" in override:
        cfg.weights = override["weights"]
    with pytest.raises(ConfigError, match=needle) as err:
        make_observer(cfg)
    assert "\n" not in str(err.value)
