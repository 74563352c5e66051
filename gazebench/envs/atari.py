"""Atari through ALE: the env factory and the frame preprocessing shared with Atari-HEAD data.

The observation is the AGIL/Atari-HEAD input: 84×84 grayscale frames, 4 stacked, uint8, shape
(4, 84, 84). The full 18-action ALE enum is always available so that Atari-HEAD action ids
(0..17) map one to one onto env actions.
"""

from __future__ import annotations

import re
from functools import lru_cache

import ale_py
import cv2
import gymnasium as gym
import numpy as np

from gazebench.runtime.errors import ConfigError, one_line

# ALE's banner ("A.L.E: Arcade Learning Environment ... [Powered by Stella]") goes to stderr at
# the first env; its warnings stay. A command's stderr is then its own: an error is one line.
ale_py.ALEInterface.setLoggerMode(ale_py.LoggerMode.Warning)
gym.register_envs(ale_py)

# ALE screens are 210 rows x 160 columns (Atari-HEAD frames have the same size).
ATARI_FRAME_HEIGHT = 210
ATARI_FRAME_WIDTH = 160
# The 18-action ALE enum, in ALE's order (Atari-HEAD stores these ids).
ALE_ACTION_MEANINGS = (
    "NOOP",
    "FIRE",
    "UP",
    "RIGHT",
    "LEFT",
    "DOWN",
    "UPRIGHT",
    "UPLEFT",
    "DOWNRIGHT",
    "DOWNLEFT",
    "UPFIRE",
    "RIGHTFIRE",
    "LEFTFIRE",
    "DOWNFIRE",
    "UPRIGHTFIRE",
    "UPLEFTFIRE",
    "DOWNRIGHTFIRE",
    "DOWNLEFTFIRE",
)
NUM_ALE_ACTIONS = len(ALE_ACTION_MEANINGS)


def resize_frame(frame: np.ndarray, resolution: int = 84) -> np.ndarray:
    """(H, W[, C]) uint8 frame -> (resolution, resolution[, C]) with area averaging.

    INTER_AREA averages the source pixels that fall into each target pixel, which keeps thin
    Atari sprites (the ball) from vanishing, as nearest or bilinear sampling can.
    """
    if frame.shape[:2] == (resolution, resolution):
        return np.ascontiguousarray(frame)
    return cv2.resize(frame, (resolution, resolution), interpolation=cv2.INTER_AREA)


def preprocess_frame(frame: np.ndarray, resolution: int = 84) -> np.ndarray:
    """RGB (H, W, 3) or grayscale (H, W) uint8 frame -> (resolution, resolution) uint8 grayscale.

    The one preprocessing used by the env and by the Atari-HEAD cache, so a cloned policy sees
    the same pixels in ALE rollouts as in training. The colour frame is shrunk first and then
    converted (both steps are linear, so the order only changes rounding), which lets the
    cache reuse the shrunk colour frame for saliency.
    """
    if frame.ndim not in (2, 3):
        raise ValueError(f"expected an (H, W, 3) or (H, W) frame, got shape {frame.shape}")
    small = resize_frame(frame, resolution)
    if small.ndim == 3:
        small = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(small, dtype=np.uint8)


def _normalise_game_name(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


@lru_cache(maxsize=1)
def _game_index() -> dict[str, str]:
    """Normalised game name -> gymnasium id for every ALE v5 env ("mspacman" -> "ALE/MsPacman-v5")."""
    index = {}
    for env_id in gym.envs.registry:
        match = re.fullmatch(r"ALE/(\w+)-v5", env_id)
        if match:
            index[_normalise_game_name(match.group(1))] = env_id
    return index


def known_atari_games() -> list[str]:
    """The game names ALE provides, as in their env ids ("Breakout", "MsPacman", ...)."""
    return sorted(env_id[4:-3] for env_id in _game_index().values())


def atari_env_id(game: str) -> str:
    """A game name in any common spelling ("breakout", "MsPacman", "ms_pacman") -> its ALE id."""
    env_id = _game_index().get(_normalise_game_name(game))
    if env_id is None:
        raise ValueError(f"unknown Atari game {game!r}; known: {', '.join(known_atari_games())}")
    return env_id


def make_raw_atari_env(
    game: str,
    frameskip: int = 4,
    repeat_action_probability: float = 0.25,
    full_action_space: bool = True,
    render_mode: str | None = None,
) -> gym.Env:
    """The ALE env with RGB (210, 160, 3) observations and no wrappers (used by the synthetic
    Atari-HEAD writer)."""
    if frameskip < 1:
        raise ValueError(f"frameskip must be >= 1, got {frameskip}")
    if not 0.0 <= repeat_action_probability <= 1.0:
        raise ValueError(
            f"repeat_action_probability must be in [0, 1], got {repeat_action_probability}"
        )
    return gym.make(
        atari_env_id(game),
        obs_type="rgb",
        frameskip=frameskip,
        repeat_action_probability=repeat_action_probability,
        full_action_space=full_action_space,
        render_mode=render_mode,
    )


def check_atari_env(game: str, field: str) -> None:
    """Start and close `game`'s ALE env once, so that a missing ROM stops a command in one
    line naming `field` before any training (ALE_ROMS_DIR, if set, is where ale-py looks)."""
    try:
        env = make_raw_atari_env(game)
    except ValueError as e:  # not an ALE game
        raise ConfigError(f"{field}: {e}") from None
    except Exception as e:  # ale-py's missing-ROM errors vary by version (FileNotFoundError, ...)
        raise ConfigError(
            f"{field}: ALE cannot load the ROM of {game} ({one_line(f'{type(e).__name__}: {e}')}); "
            "ale-py >= 0.9 ships the ROMs (pip install 'ale-py>=0.9', and check ALE_ROMS_DIR), "
            "or set eval.rollouts=0"
        ) from None
    env.close()


class AtariGrayResize(gym.ObservationWrapper):
    """RGB ALE frame -> (resolution, resolution) uint8 grayscale via `preprocess_frame`."""

    def __init__(self, env: gym.Env, resolution: int = 84) -> None:
        super().__init__(env)
        self.resolution = resolution
        self.observation_space = gym.spaces.Box(
            0, 255, shape=(resolution, resolution), dtype=np.uint8
        )

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return preprocess_frame(observation, self.resolution)


def make_atari_env(
    game: str,
    frameskip: int = 4,
    repeat_action_probability: float = 0.25,
    full_action_space: bool = True,
    frame_stack: int = 4,
    resolution: int = 84,
    seed: int | None = None,
    render_mode: str | None = None,
) -> gym.Env:
    """ALE env with (frame_stack, resolution, resolution) uint8 observations.

    Defaults follow the ALE v5 protocol (Machado et al. 2018): frameskip 4 and sticky actions
    with p = 0.25. With `seed`, the env is reset once with that seed and its action space
    seeded, so the first episode and any sampled actions are reproducible.
    """
    if frame_stack < 1:
        raise ValueError(f"frame_stack must be >= 1, got {frame_stack}")
    if resolution < 8:
        raise ValueError(f"resolution must be >= 8, got {resolution}")
    env: gym.Env = make_raw_atari_env(
        game, frameskip, repeat_action_probability, full_action_space, render_mode
    )
    env = AtariGrayResize(env, resolution)
    # "reset" padding repeats the first frame, as DQN-style stacks do at episode start.
    env = gym.wrappers.FrameStackObservation(env, frame_stack, padding_type="reset")
    if seed is not None:
        env.reset(seed=seed)
        env.action_space.seed(seed)
    return env
