"""The ALE factory: observation format, action set, settings and game names."""

from __future__ import annotations

import numpy as np
import pytest

from gazebench.envs.atari import (
    NUM_ALE_ACTIONS,
    atari_env_id,
    make_atari_env,
    preprocess_frame,
)


def test_observation_is_a_uint8_stack_of_four_84px_frames() -> None:
    env = make_atari_env("breakout", seed=0)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (4, 84, 84) and obs.dtype == np.uint8
    assert env.observation_space.shape == (4, 84, 84)
    assert env.observation_space.contains(obs)
    # At reset the stack is the first frame repeated.
    assert all(np.array_equal(obs[0], obs[k]) for k in range(1, 4))
    for _ in range(3):
        obs, *_ = env.step(1)  # FIRE
    # The newest frame is exactly the shared preprocessing of the screen.
    screen = env.unwrapped.ale.getScreenRGB()
    assert np.array_equal(obs[-1], preprocess_frame(screen, 84))
    env.close()


def test_full_action_space_has_18_actions() -> None:
    env = make_atari_env("Breakout")
    assert env.action_space.n == NUM_ALE_ACTIONS == 18
    assert env.unwrapped.get_action_meanings()[:6] == [
        "NOOP",
        "FIRE",
        "UP",
        "RIGHT",
        "LEFT",
        "DOWN",
    ]
    env.close()


def test_frameskip_sticky_actions_stack_and_resolution_are_settable() -> None:
    env = make_atari_env(
        "ms_pacman", frameskip=2, repeat_action_probability=0.0, frame_stack=2, resolution=64
    )
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2, 64, 64)
    assert env.unwrapped._frameskip == 2
    assert env.unwrapped.ale.getFloat("repeat_action_probability") == pytest.approx(0.0)
    env.close()
    env = make_atari_env("MsPacman", repeat_action_probability=0.5)
    assert env.unwrapped.ale.getFloat("repeat_action_probability") == pytest.approx(0.5)
    assert env.unwrapped._frameskip == 4
    env.close()
    with pytest.raises(ValueError, match="frameskip"):
        make_atari_env("breakout", frameskip=0)


@pytest.mark.parametrize(
    "name, env_id",
    [
        ("breakout", "ALE/Breakout-v5"),
        ("Breakout", "ALE/Breakout-v5"),
        ("MsPacman", "ALE/MsPacman-v5"),
        ("ms_pacman", "ALE/MsPacman-v5"),
        ("space-invaders", "ALE/SpaceInvaders-v5"),
    ],
)
def test_game_names_in_any_spelling(name: str, env_id: str) -> None:
    assert atari_env_id(name) == env_id


def test_unknown_game_is_one_line_listing_known_games() -> None:
    with pytest.raises(ValueError) as err:
        make_atari_env("pacmann")
    message = str(err.value)
    assert "'pacmann'" in message and "\n" not in message
    assert "Breakout" in message and "MsPacman" in message


def test_preprocess_frame_grayscale_and_rgb() -> None:
    rgb = np.zeros((210, 160, 3), np.uint8)
    rgb[:105] = (255, 255, 255)
    out = preprocess_frame(rgb)
    assert out.shape == (84, 84) and out.dtype == np.uint8
    assert out[:40].min() == 255 and out[44:].max() == 0
    assert np.array_equal(preprocess_frame(rgb[..., 0]), out)


def test_the_flicker_check_finds_ghosts_where_the_ram_puts_them() -> None:
    """scripts/mspacman_flicker.py (docs/results/tagil): a ghost colour in the patch at a
    ghost's RAM position counts as drawn; the maze and background alone do not."""
    from conftest import load_script

    flicker = load_script("mspacman_flicker")
    frame = np.zeros((210, 160, 3), np.uint8)
    frame[...] = (0, 28, 136)
    frame[50:52, :] = (228, 111, 111)
    assert not flicker.drawn(frame, 80, 50)
    frame[48:52, 78:82] = (200, 72, 72)  # blinky
    assert flicker.drawn(frame, 80, 50) and not flicker.drawn(frame, 120, 50)


def test_ale_prints_no_banner_so_an_error_stays_one_line() -> None:
    """ALE writes "A.L.E: Arcade Learning Environment ... [Powered by Stella]" to stderr at its
    first env; gazebench quiets it (once a process, so in a fresh one)."""
    import subprocess
    import sys

    code = (
        "from gazebench.envs.atari import make_atari_env; make_atari_env('Breakout').reset(seed=0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "A.L.E" not in out.stderr and "Stella" not in out.stderr, out.stderr
