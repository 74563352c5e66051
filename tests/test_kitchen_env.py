"""KitchenSearch env: API, layouts, success rule, rewards, geodesics, masks (32 px, fast)."""

from __future__ import annotations

import importlib
import math

import gymnasium as gym
import numpy as np
import pytest

import gazebench.envs.kitchen as kitchen
from gazebench.envs.kitchen import (
    ENV_ID,
    GazeSearchReward,
    KitchenSearchEnv,
    PeekabotReward,
    StepState,
    make_kitchen_env,
)
from gazebench.envs.kitchen.grid import DIRECTIONS, distance_field, geodesic_distance
from gazebench.envs.kitchen.layout import LayoutConfig, generate_layout, seed_range, seed_split
from gazebench.envs.kitchen.preview import draw_trajectory, top_down_map, write_preview

RES = 32


@pytest.fixture
def env():
    e = make_kitchen_env(resolution=RES)
    yield e
    e.close()


def facing_target(env: KitchenSearchEnv, cell: tuple[int, int]) -> tuple[int, float, dict]:
    """Heading toward the target from ``cell`` and the pitch that shows most of it."""
    x, y = env.layout.nav.cell_centre(cell)
    tx, ty, _ = env.layout.target_centre
    heading = int(round(math.degrees(math.atan2(ty - y, tx - x)) / 45.0)) % 8
    best = None
    for pitch in (-60.0, -30.0, 0.0, 30.0):
        _, info = env.set_pose(cell, heading, pitch)
        if best is None or info["visible_fraction"] > best[2]["visible_fraction"]:
            best = (heading, pitch, info)
    return best


def best_goal_cell(env: KitchenSearchEnv) -> tuple[int, int]:
    nav = env.layout.nav
    score = np.where(nav.goal, nav.goal_fraction, -1.0)
    return tuple(int(v) for v in np.unravel_index(int(np.argmax(score)), score.shape))


# ---------------------------------------------------------------- API


def test_passes_gymnasium_env_checker():
    from gymnasium.utils.env_checker import check_env

    e = gym.make(ENV_ID, resolution=RES)
    check_env(e.unwrapped)
    e.close()


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_import_gazebench_alone_registers_the_env():
    """A Gymnasium user needs only `import gazebench`; the env passes the env checker."""
    import subprocess
    import sys

    code = (
        "import gazebench, gymnasium as gym\n"
        "from gymnasium.utils.env_checker import check_env\n"
        "e = gym.make('gazebench/KitchenSearch-v0', resolution=32)\n"
        "check_env(e.unwrapped); e.close(); print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stderr[-2000:]


def test_registered_id_factory_and_reimport():
    importlib.reload(kitchen)  # registering twice must not raise
    e = gym.make(ENV_ID, resolution=RES, complexity="cluttered")
    assert isinstance(e.unwrapped, KitchenSearchEnv)
    assert e.observation_space == gym.spaces.Box(0, 255, (RES, RES, 3), np.uint8)
    obs, info = e.reset(seed=0)
    assert obs.dtype == np.uint8 and obs.shape == (RES, RES, 3)
    for key in (
        "success",
        "distance_m",
        "visible_fraction",
        "collided",
        "position",
        "yaw_deg",
        "pitch_deg",
        "steps",
        "target_mask",
        "layout_seed",
        "cell",
        "shortest_path_m",
        "reachable_cells",
        "geodesic_m",
    ):
        assert key in info, key
    assert info["target_mask"].shape == (RES, RES) and info["target_mask"].dtype == bool
    assert info["position"].dtype == np.float32
    e.close()
    assert set(kitchen.COMPLEXITIES) == {"simple", "cluttered", "complex"}
    assert set(kitchen.TARGETS) == {"microwave", "fridge", "toaster", "kettle"}
    assert set(kitchen.ACTION_SETS) == {"full", "seed7"} and set(kitchen.BACKGROUNDS) == {
        "plain",
        "textured",
    }


def test_action_sets():
    full = make_kitchen_env(resolution=RES, stop_action=True)
    seed7 = make_kitchen_env(resolution=RES, actions="seed7")
    assert full.action_space.n == 9 and full.action_names[-1] == "stop"
    assert seed7.action_space.n == 7 and "move_back" not in seed7.action_names
    full.close()
    seed7.close()


# ---------------------------------------------------------------- layouts


@pytest.mark.parametrize("complexity", ["simple", "cluttered", "complex"])
def test_layout_is_a_function_of_the_seed(complexity):
    cfg = LayoutConfig(complexity=complexity, obstacles=True, background="textured")
    a, b, c = generate_layout(11, cfg), generate_layout(11, cfg), generate_layout(12, cfg)
    assert a.parts == b.parts and np.array_equal(a.nav.free, b.nav.free)
    assert a.parts != c.parts
    # The target is reachable: every admissible start has a finite path to a success cell.
    assert a.nav.goal.any() and np.isfinite(a.nav.to_goal_m[a.nav.start]).all()
    assert [a.parts[k].kind for k in a.target_parts] == ["target"] * len(a.target_parts)


def test_a_stove_run_of_exactly_the_minimum_length_builds():
    """Complex layout 695 has a counter run of exactly stove_w + 0.6 m, whose stove range came
    out a rounding error below zero wide, and crashed every env that drew it ("high - low < 0",
    4 of the 12 complex runs of the fusion_complexity grid)."""
    layout = generate_layout(695, LayoutConfig(complexity="complex"))
    assert any(p.kind == "stove" for p in layout.parts)


@pytest.mark.slow  # 1,000 layouts of each complexity: about 30 s
@pytest.mark.parametrize("complexity", ["simple", "cluttered", "complex"])
def test_a_thousand_layouts_of_each_complexity_build(complexity):
    lo, _ = seed_range("train")
    for seed in range(1000):
        generate_layout(lo + seed, LayoutConfig(complexity=complexity))


def test_complex_layouts_use_both_multi_room_plans():
    plans = {generate_layout(s, LayoutConfig(complexity="complex")).plan for s in range(8)}
    assert plans == {"L", "two_room"}
    assert {generate_layout(s, LayoutConfig()).plan for s in range(3)} == {"rect"}


def test_room_size_and_target_placement():
    placements = set()
    for seed in range(6):
        for target in ("microwave", "fridge", "toaster", "kettle"):
            lay = generate_layout(seed, LayoutConfig(target=target))
            assert all(4.0 <= s <= 8.0 for s in lay.size_m)
            walls = [p for p in lay.parts if p.kind == "wall"]
            assert all(p.pos[2] + p.size[2] == pytest.approx(2.5) for p in walls)
            body = lay.parts[lay.target_parts[0]]
            half_height = body.size[1] if body.shape == "cylinder" else body.size[2]
            bottom = body.pos[2] - half_height
            if target == "fridge":
                assert bottom == pytest.approx(0.0, abs=1e-6)  # stands on the floor
            elif target == "microwave":
                # On a counter (0.9 m) or hung over the stove under the cabinets (1.45 m).
                assert bottom == pytest.approx(0.9) or bottom == pytest.approx(1.45)
                placements.add(round(bottom, 2))
            else:
                assert bottom == pytest.approx(0.9)  # on a counter
            assert sum(p.kind == "target" for p in lay.parts) == len(lay.target_parts)
    assert placements == {0.9, 1.45}


def test_train_and_test_seeds_are_disjoint():
    (tr_lo, tr_hi), (te_lo, te_hi) = seed_range("train"), seed_range("test")
    assert tr_hi <= te_lo or te_hi <= tr_lo
    assert (
        seed_split(tr_lo) == "train" and seed_split(te_lo) == "test" and seed_split(te_hi) is None
    )
    e = make_kitchen_env(resolution=RES, split="test")
    seeds = {e.reset(seed=s)[1]["layout_seed"] for s in range(3)}
    assert len(seeds) == 3 and all(te_lo <= s < te_hi for s in seeds)
    e.close()
    with pytest.raises(ValueError, match="env.layout_seed"):
        make_kitchen_env(split="test", layout_seed=5)
    with pytest.raises(ValueError, match="env.layout_seed"):
        make_kitchen_env(split="train", layout_seed=te_lo)


def test_reset_is_reproducible():
    a, b = make_kitchen_env(resolution=RES), make_kitchen_env(resolution=RES)
    obs_a, info_a = a.reset(seed=7)
    a.step(0)
    obs_a2, info_a2 = a.reset(seed=7)
    obs_b, info_b = b.reset(seed=7)
    assert np.array_equal(obs_a, obs_a2) and np.array_equal(obs_a, obs_b)
    assert info_a["layout_seed"] == info_b["layout_seed"] and info_a["cell"] == info_b["cell"]
    _, info_c = b.reset(seed=8)
    assert info_c["layout_seed"] != info_a["layout_seed"]
    a.close()
    b.close()


def test_fixed_layout_seed_keeps_the_layout(env):
    e = make_kitchen_env(resolution=RES, layout_seed=42)
    assert {e.reset(seed=s)[1]["layout_seed"] for s in range(3)} == {42}
    e.close()


# ---------------------------------------------------------------- geodesic


def test_geodesic_distance_on_hand_made_grid():
    # 5 x 5 grid, a wall at i = 2 for j = 0..3; the only way round is through (2, 4).
    free = np.ones((5, 5), dtype=bool)
    free[2, 0:4] = False
    # By hand: (0,0)->(1,1) diagonal, up to (1,4), across to (3,4), diagonal to (4,3),
    # down to (4,0). The diagonal (1,3)->(2,4) would cut the corner of (2,3): not allowed.
    expected = 0.5 * (2 * math.sqrt(2) + 8)
    assert geodesic_distance(free, (0, 0), [(4, 0)], 0.5) == pytest.approx(expected)
    goals = np.zeros_like(free)
    goals[4, 0] = goals[0, 4] = True  # nearest goal wins
    assert geodesic_distance(free, (0, 0), goals, 1.0) == pytest.approx(4.0)
    free[2, 4] = False
    assert geodesic_distance(free, (0, 0), [(4, 0)], 1.0) == math.inf
    field = distance_field(free, [(0, 0)], 1.0)
    assert field[1, 1] == pytest.approx(math.sqrt(2)) and field[4, 0] == math.inf


def test_shortest_path_at_reset_matches_grid(env):
    _, info = env.reset(seed=3)
    nav = env.layout.nav
    expected = geodesic_distance(nav.free, info["cell"], nav.goal, nav.grid_m)
    assert info["shortest_path_m"] == pytest.approx(expected) and 0 < expected < math.inf
    assert info["reachable_cells"] == env.reachable_cells().sum() > 10


# ---------------------------------------------------------------- motion


def test_walking_into_a_wall_collides_and_stays(env):
    env.reset(seed=1)
    free = env.layout.nav.free
    cell = heading = None
    for i, j in np.argwhere(free):
        for h in (0, 2, 4, 6):
            di, dj = DIRECTIONS[h]
            if not free[i + di, j + dj]:
                cell, heading = (int(i), int(j)), h
                break
        if cell:
            break
    env.set_pose(cell, heading, 0.0)
    ahead = env.action_names.index("move_ahead")
    _, r1, _, _, info1 = env.step(ahead)
    _, r2, _, _, info2 = env.step(ahead)
    assert info1["collided"] and info2["collided"] and info2["cell"] == cell
    # Seed000 defaults: -0.01 step, -0.05 first bump, -0.1 for bumping again.
    assert r1 == pytest.approx(-0.06) and r2 == pytest.approx(-0.11)
    _, _, _, _, info3 = env.step(env.action_names.index("rotate_left"))
    assert not info3["collided"]


def test_diagonal_move_stays_on_lattice(env):
    env.reset(seed=2)
    free = env.layout.nav.free
    open_cells = [
        (int(i), int(j))
        for i, j in np.argwhere(free)
        if i >= 2 and j >= 2 and free[i - 2 : i + 3, j - 2 : j + 3].all()
    ]
    cell = open_cells[0]
    env.set_pose(cell, 1, 0.0)  # heading 45 deg
    _, _, _, _, info = env.step(env.action_names.index("move_ahead"))
    assert info["cell"] == (cell[0] + 1, cell[1] + 1) and not info["collided"]
    x0, y0 = env.layout.nav.cell_centre(cell)
    assert info["position"] == pytest.approx([x0 + 0.25, y0 + 0.25])
    _, _, _, _, info = env.step(env.action_names.index("move_left"))  # strafe = heading 135
    assert info["cell"] == (cell[0], cell[1] + 2)


def test_pitch_is_clamped(env):
    env.reset(seed=0)
    up = env.action_names.index("look_up")
    pitches = [env.step(up)[4]["pitch_deg"] for _ in range(3)]
    assert pitches == [30.0, 60.0, 60.0]


# ---------------------------------------------------------------- success


def test_success_close_and_facing_but_not_far():
    e = make_kitchen_env(resolution=RES, layout_seed=5)
    e.reset(seed=0)
    cell = best_goal_cell(e)
    heading, pitch, info = facing_target(e, cell)
    assert info["distance_m"] <= 1.5 and info["visible_fraction"] >= 0.05 and info["success"]
    assert info["visible_fraction"] == pytest.approx(info["target_mask"].mean())
    # Turning away loses sight of the target.
    _, info = e.set_pose(cell, (heading + 4) % 8, 0.0)
    assert not info["success"] and info["visible_fraction"] < 0.05
    # A step that keeps it in view ends the episode as a success (done_on_success).
    e.set_pose(cell, (heading + 1) % 8, pitch)
    _, reward, terminated, _, info = e.step(e.action_names.index("rotate_right"))
    assert info["success"] and terminated and reward > 9.0
    # Far away but in view: not a success.
    far = [tuple(int(v) for v in c) for c in np.argwhere(e.layout.nav.start)]
    far.sort(key=lambda c: e.layout.nav.to_goal_m[c])
    seen = None
    for c in far[:60]:
        h, p, inf = facing_target(e, c)
        if inf["visible_fraction"] > 0.0:
            seen = inf
            break
    assert seen is not None and seen["distance_m"] > 1.5 and not seen["success"]
    e.close()


def test_stop_action_decides_success():
    e = make_kitchen_env(resolution=RES, layout_seed=5, stop_action=True)
    e.reset(seed=0)
    stop = e.action_names.index("stop")
    cell = best_goal_cell(e)
    heading, pitch, info = facing_target(e, cell)
    assert not info["success"]  # in view and close, but no STOP yet
    e.set_pose(cell, (heading + 1) % 8, pitch)
    _, _, terminated, _, info = e.step(e.action_names.index("rotate_right"))
    assert not terminated and not info["success"]
    _, _, terminated, _, info = e.step(stop)
    assert terminated and info["success"]
    e.reset(seed=0)
    _, _, terminated, _, info = e.step(stop)
    assert terminated and not info["success"]
    e.close()


def test_truncates_at_max_steps():
    e = make_kitchen_env(resolution=RES, max_steps=3)
    e.reset(seed=0)
    rot = e.action_names.index("rotate_left")
    flags = [e.step(rot)[3] for _ in range(3)]
    assert flags == [False, False, True]
    e.close()


# ---------------------------------------------------------------- rewards


def S(**kw) -> StepState:
    base = dict(success=False, distance_m=3.0, visible_fraction=0.0)
    base.update(kw)
    return StepState(**base)


def test_seed000_reward_terms_and_no_farming():
    r = GazeSearchReward()
    r.reset()
    assert r(S(), S()) == pytest.approx(-0.01)
    assert r(S(), S(collided=True)) == pytest.approx(-0.06)
    assert r(S(), S(collided=True, repeated_blocked=True)) == pytest.approx(-0.11)
    seen = S(visible_fraction=0.05, distance_m=1.5)  # score (1 * 1) / 2.5 = 0.4
    assert r(S(), seen) == pytest.approx(-0.01 + 0.4)
    assert r(seen, S()) == pytest.approx(-0.01)
    assert r(S(), seen) == pytest.approx(-0.01)  # seen again: nothing more to earn
    closer = S(visible_fraction=0.05, distance_m=0.5)  # score 2 / 2.5 = 0.8
    assert r(seen, closer) == pytest.approx(-0.01 + 0.4)
    assert r(closer, S(success=True, visible_fraction=0.05, distance_m=0.5)) == pytest.approx(
        -0.01 + 10.0
    )
    r.reset()
    assert r(S(), seen) == pytest.approx(-0.01 + 0.4)  # a new episode pays again
    r.reset()
    assert r(seen, seen) == pytest.approx(-0.01)  # visible from the start is not paid
    custom = GazeSearchReward(step_penalty=0.0, visibility_scale=2.0, success_bonus=1.0)
    assert custom(S(), seen) == pytest.approx(0.8)


def test_seed000_reward_scale_and_geodesic_shaping():
    plain, scaled = GazeSearchReward(), GazeSearchReward(scale=0.1)
    assert scaled(S(), S(collided=True)) == pytest.approx(0.1 * plain(S(), S(collided=True)))
    shaped = GazeSearchReward(step_penalty=0.0, geodesic_shaping=1.0, shaping_gamma=0.9)
    # gamma * Phi(s') - Phi(s), Phi = -geodesic: a step from 2.0 m to 1.75 m gains 2 - 0.9*1.75.
    assert shaped(S(geodesic_m=2.0), S(geodesic_m=1.75)) == pytest.approx(2.0 - 0.9 * 1.75)
    assert shaped(S(geodesic_m=1.75), S(geodesic_m=2.0)) == pytest.approx(1.75 - 0.9 * 2.0)
    # At the terminal success step the potential is 0; an unreachable cell shapes nothing.
    win = S(geodesic_m=0.0, success=True, visible_fraction=0.05, distance_m=1.0)
    assert shaped(S(geodesic_m=0.25), win) == pytest.approx(0.25 + 10.0 + 0.6)  # + visibility 0.6
    assert shaped(S(geodesic_m=math.inf), S(geodesic_m=1.0)) == pytest.approx(0.0)
    # With shaping_gamma=1 (the default, Habitat's form) a loop back to the start earns
    # exactly nothing, and standing still earns nothing: no farming.
    loop = [2.0, 1.75, 2.0, 2.0]
    total = sum(
        GazeSearchReward(step_penalty=0.0, visibility_scale=0.0, geodesic_shaping=1.0)(
            S(geodesic_m=a), S(geodesic_m=b)
        )
        for a, b in zip(loop, loop[1:], strict=False)
    )
    assert total == pytest.approx(0.0)


def test_peekabot_reward_signs():
    r = PeekabotReward()
    nearer = r(S(distance_m=3.0), S(distance_m=2.75))
    farther = r(S(distance_m=2.75), S(distance_m=3.0))
    assert nearer == pytest.approx(-0.001 + 0.001 * 0.25)
    assert farther == pytest.approx(-0.001 - 0.001 * 0.25) and nearer > farther
    assert r(S(), S(collided=True)) == pytest.approx(-0.001 - 0.1)
    assert r(S(), S(success=True)) == pytest.approx(1.0 - 0.001 + 0.0)
    assert PeekabotReward(goal=5, haste=0)(S(), S(success=True)) == pytest.approx(5.0)


def test_env_uses_the_given_reward():
    e = make_kitchen_env(
        resolution=RES, reward=PeekabotReward(haste=1.0, proximity=0.0, collision=0.0)
    )
    e.reset(seed=0)
    assert e.step(e.action_names.index("rotate_left"))[1] == pytest.approx(-1.0)
    e.close()


# ---------------------------------------------------------------- rendering


@pytest.mark.parametrize("fov", [30.0, 60.0, 90.0])
def test_fov_values_construct_and_step(fov):
    e = make_kitchen_env(resolution=RES, fov_deg=fov, layout_seed=5)
    e.reset(seed=0)
    assert e.renderer.model.cam_fovy[0] == pytest.approx(fov)
    obs, *_ = e.step(0)
    assert obs.shape == (RES, RES, 3)
    e.close()


def test_narrower_fov_magnifies_the_target():
    fractions = []
    for fov in (90.0, 30.0):
        e = make_kitchen_env(resolution=RES, fov_deg=fov, layout_seed=5)
        e.reset(seed=0)
        # Same far pose for both, looking straight at the target.
        far = max(
            (tuple(int(v) for v in c) for c in np.argwhere(e.layout.nav.start)),
            key=lambda c: -e.layout.nav.to_goal_m[c],
        )
        x, y = e.layout.nav.cell_centre(far)
        tx, ty, tz = e.layout.target_centre
        e.renderer.set_camera(
            x,
            y,
            math.degrees(math.atan2(ty - y, tx - x)),
            math.degrees(math.atan2(tz - 1.5, math.hypot(tx - x, ty - y))),
        )
        _, mask = e.renderer.render_rgb_and_mask()
        fractions.append(mask.mean())
        e.close()
    assert fractions[1] > 3 * fractions[0] > 0


def test_resolution_224_steps():
    e = make_kitchen_env(resolution=224)
    obs, info = e.reset(seed=0)
    obs, *_, info = e.step(0)
    assert obs.shape == (224, 224, 3) and info["target_mask"].shape == (224, 224)
    e.close()


def test_depth_mask_agrees_with_segmentation():
    views = 0
    for target, seed in (("microwave", 5), ("fridge", 6), ("kettle", 7), ("toaster", 8)):
        e = make_kitchen_env(resolution=64, target=target, layout_seed=seed, complexity="cluttered")
        e.reset(seed=0)
        cell = best_goal_cell(e)
        heading, pitch, _ = facing_target(e, cell)
        for dh in (0, 1, -1):
            _, info = e.set_pose(cell, (heading + dh) % 8, pitch)
            depth_mask = info["target_mask"]
            seg_mask = e.renderer.segmentation_mask()
            if seg_mask.sum() < 20:
                continue
            iou = (depth_mask & seg_mask).sum() / (depth_mask | seg_mask).sum()
            assert iou > 0.9, (target, dh, iou)
            views += 1
        e.close()
    assert views >= 4


def test_target_out_of_view_gives_empty_mask(env):
    env.reset(seed=0)
    cell = best_goal_cell(env)
    heading, _, _ = facing_target(env, cell)
    _, info = env.set_pose(cell, (heading + 4) % 8, 0.0)
    assert not info["target_mask"].any() and info["visible_fraction"] == 0.0
    assert not env.renderer.segmentation_mask().any()


def test_textured_backgrounds_differ_from_plain():
    frames = []
    for background in ("plain", "textured"):
        e = make_kitchen_env(resolution=RES, layout_seed=9, background=background)
        frames.append(e.reset(seed=0)[0])
        mats = {p.material for p in e.layout.parts if p.kind in ("wall", "floor")}
        assert (mats == {None}) == (background == "plain")
        e.close()
    assert not np.array_equal(frames[0], frames[1])


def test_raw_render_rate_hooks(env):
    env.reset(seed=0)
    assert env.renderer.render_rgb().shape == (RES, RES, 3)
    assert kitchen.raw_render_rate(env, 16) > 0 and kitchen.env_step_rate(env, 16) > 0


# ---------------------------------------------------------------- state, preview


def test_get_state_set_state_resumes_exactly(env):
    env.reset(seed=4)
    for a in (0, 4, 0):
        env.step(a)
    state = env.get_state()
    actions = [0, 5, 0, 2, 7]
    first = [env.step(a) for a in actions]
    env.set_state(state)
    second = [env.step(a) for a in actions]
    for (o1, r1, *_), (o2, r2, *_) in zip(first, second, strict=True):
        assert np.array_equal(o1, o2) and r1 == r2


def test_preview_and_top_down_map(tmp_path, env):
    out = write_preview(
        tmp_path / "p.png",
        layout_seed=None,
        split="test",
        resolution=RES,
        n_frames=3,
        complexity="complex",
    )
    import cv2

    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] == 512 and img.shape[1] > 512
    env.reset(seed=0)
    top = top_down_map(env)
    assert top.dtype == np.uint8 and top.ndim == 3
    target = np.all(top == (220, 30, 30), axis=-1)
    assert target.any()  # the target is drawn
    traj = [env.position]
    for _ in range(4):
        traj.append(env.step(0)[4]["position"])
    drawn = draw_trajectory(top, env, traj)
    assert drawn.shape == top.shape and (drawn != top).any()


def test_curriculum_starts_near_the_goal_then_anywhere():
    """Start distances grow with the env's own step count; the clock survives get/set_state."""
    env = make_kitchen_env(resolution=RES, curriculum_start_m=0.5, curriculum_steps=400)
    early, late = [], []
    env.reset(seed=3)
    for episode in range(30):
        info = env.reset()[1] if episode else env.reset(seed=3)[1]
        (early if episode < 8 else late).append(info["geodesic_m"])
        if episode == 8:
            snapshot = env.get_state()
        for _ in range(50):  # 8 episodes of 50 steps reach the end of the 400-step ramp
            env.step(0)
    assert early[0] <= 0.5 + 1e-6  # at the start: within the starting radius
    assert np.mean(early) < np.mean(late)
    assert max(late) > 2.0  # after the ramp: the layout's far starts come back
    twin = make_kitchen_env(resolution=RES, curriculum_start_m=0.5, curriculum_steps=400)
    twin.reset(seed=0)
    twin.set_state(snapshot)
    assert twin.start_limit_m(np.array([9.0])) == env_limit_at(snapshot, 9.0)
    env.close()
    twin.close()


def env_limit_at(snapshot: dict, far: float) -> float:
    """The curriculum radius a 0.5 m -> far ramp over 400 steps gives at the snapshot's clock."""
    t = min(1.0, snapshot["total_steps"] / 400)
    return 0.5 + t * (far - 0.5) if t < 1.0 else None


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"resolution": -1}, "env.resolution=-1: must be a positive integer"),
        ({"resolution": 8.5}, "env.resolution=8.5"),
        ({"fov_deg": 0}, "env.fov_deg=0: must be in (0, 180)"),
        ({"fov_deg": 180}, "env.fov_deg=180"),
        ({"complexity": "foo"}, "env.complexity='foo': must be one of simple, cluttered, complex"),
        (
            {"target": "sofa"},
            "env.target='sofa': must be one of microwave, fridge, toaster, kettle",
        ),
        ({"background": "wood"}, "env.background='wood'"),
        ({"actions": "seed6"}, "env.actions='seed6': must be one of full, seed7"),
        ({"split": "val"}, "env.split='val': must be one of train, test"),
        ({"obstacles": "yes"}, "env.obstacles='yes'"),
        ({"stop_action": 1}, "env.stop_action=1"),
        ({"done_on_success": None}, "env.done_on_success=None"),
        ({"grid_m": 0}, "env.grid_m=0"),
        ({"max_steps": 0}, "env.max_steps=0: must be a positive integer"),
        ({"layout_seed": -3}, "env.layout_seed=-3"),
        ({"layout_seed": "a"}, "env.layout_seed='a'"),
        ({"success_distance_m": -1.0}, "env.success_distance_m=-1.0"),
        ({"success_visible_fraction": 1.5}, "env.success_visible_fraction=1.5: must be in (0, 1]"),
        ({"reward": 3}, "env.reward=3"),
        ({"render_mode": "human"}, "env.render_mode='human'"),
        ({"curriculum_start_m": 0}, "env.curriculum_start_m=0: must be null or a positive"),
        ({"curriculum_steps": -1}, "env.curriculum_steps=-1: must be a non-negative integer"),
    ],
)
def test_bad_arguments_name_the_field(kwargs, message):
    with pytest.raises(ValueError) as err:
        KitchenSearchEnv(**kwargs)
    text = str(err.value)
    assert text.startswith(message) and "\n" not in text


def test_validator_rejects_unknown_keys_and_fills_defaults():
    with pytest.raises(ValueError, match="env.colour: unknown key"):
        kitchen.validate_kitchen_args(colour="red")
    assert kitchen.validate_kitchen_args(fov_deg=60)["resolution"] == 84
