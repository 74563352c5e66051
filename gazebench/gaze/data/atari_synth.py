"""Synthetic Atari-HEAD demonstrations, written in exactly the real dataset's on-disk format.

A scripted demonstrator plays the game in ALE from RAM object positions; it stands in for the
human players of Atari-HEAD, whose data cannot be downloaded here. Its files are read by
the same `AtariHeadDataset` as real data, so that loader is the only reading path.

RAM addresses come from the AtariARI annotations (Anand et al. 2019, "Unsupervised state
representation learning in Atari") and were checked here against the rendered frames
(ale-py 0.12, 600-1,500 steps of random play per game, object pixels found by colour):

- Breakout: ball x = RAM[99] - 48.5 and ball y = RAM[101] + 10.5 in frame pixels (fit
  r > 0.9999); paddle left edge = RAM[72] - 47 (exact), 16 px wide, rows 189-192.
- MsPacman: Ms. Pac-Man x = RAM[10] - 8, y = RAM[16] + 6 (sprite centre, r > 0.997); ghost k
  at RAM[6 + k], RAM[12 + k] with the same offsets (blinky is k = 3, pinky k = 2, r > 0.999).

Difficulty and reaction time. Each decision gets a difficulty d in [0, 1] from the game state
(see the demonstrators), and its reaction time is

    duration_ms = 30 + 42 d + 4 z,   z ~ N(0, 1),

plus, with probability 0.5 %, an attention lapse of U(40, 120) ms; clipped to >= 5 ms and
rounded. Without a lapse an easy state (d = 0) never exceeds the 60 ms that TAGIL calls hard
(7.5 sigma), d = 0.5 does 1 % of the time, d = 0.71 half the time and d = 1 99.9 %, so
whether a state is hard follows mostly from the state: a difficulty head can learn it (with d
itself known, flagging P(hard | d) > 0.5 finds 70 % of the hard states of the default set).
Over the states the Breakout demonstrator meets (6 x 500 decisions, seed 0) 7 % are hard.

Gaze. About one sample per ms of reaction time (the EyeLink 1000 in Atari-HEAD samples at
1 kHz), capped at 400: a fixation on each attended object in turn, offset from the object by
N(0, 3 px) and jittered by N(0, 1.5 px) tracker noise, in the 160×210 frame. On 3 % of frames
a few samples land off the screen (a blink or track loss), as in real data; the loader drops
them.

Files. Trial ids start at 150 (Breakout) or 155 (MsPacman) and step by 31: the first trial is
below 180, so, as in real Atari-HEAD, its episode_id and score columns are null. The second
trial continues the first (load_trial = first id, its ALE state restored), so with two or more
trials there is a load_trial chain. Every label file ends with an all-null row (frame id
kept, its frame in the archive), and subject ids in meta_data.csv have a leading space.
"""

from __future__ import annotations

import csv
import io
import os
import shutil
import tarfile
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from gazebench.envs.atari import ATARI_FRAME_HEIGHT, ATARI_FRAME_WIDTH, make_raw_atari_env
from gazebench.gaze.data.atari_head import (
    HARD_THRESHOLD_MS,
    LABEL_HEADER,
    META_FILE,
    META_HEADER,
    NULL,
    normalise_game_name,
)

# Reaction-time model (module docstring).
_RT_BASE_MS, _RT_GAIN_MS, _RT_NOISE_MS = 30.0, 42.0, 4.0
_LAPSE_P, _LAPSE_MS = 0.005, (40.0, 120.0)
# Part of a synthetic set's cache key: a set written by an older generator is not reused.
SYNTH_VERSION = 2
_MIN_RT_MS = 5.0
_MAX_GAZE_SAMPLES = 400
_FIXATION_OFFSET_PX = 3.0
_TRACKER_NOISE_PX = 1.5
_OFFSCREEN_P = 0.03

# ALE full action set ids (gazebench.envs.atari.ALE_ACTION_MEANINGS).
NOOP, FIRE, UP, RIGHT, LEFT, DOWN = 0, 1, 2, 3, 4, 5


@dataclass
class Decision:
    """What the demonstrator did in one state and where it looked."""

    action: int
    difficulty: float  # in [0, 1]
    targets: np.ndarray  # (T, 2) x,y centres of the attended objects, frame pixels
    weights: np.ndarray  # (T,) share of the gaze samples on each


class BreakoutDemonstrator:
    """Moves the paddle under the ball; FIRE when no ball is in play.

    Difficulty: the ball is low (towards the paddle) and far from the paddle,
    d = sqrt(low * far), low = clip((ball_y - 100) / 90, 0, 1),
    far = clip((|ball_x - paddle_x| - 6) / 16, 0, 1): the paddle must cover 16 px, its own width,
    or more while the ball drops.
    Gaze: the ball and the paddle, more on the paddle as the ball comes down.
    """

    folder = "breakout"
    ball_x, ball_y, paddle_x = 99, 101, 72  # RAM addresses, verified (module docstring)
    paddle_row = 190.5

    def __init__(self) -> None:
        self.prev_action = NOOP

    def decide(self, ram: np.ndarray, frame: np.ndarray, rng: np.random.Generator) -> Decision:
        bx = float(ram[self.ball_x]) - 48.5
        by = float(ram[self.ball_y]) + 10.5
        px = float(ram[self.paddle_x]) - 39.5
        paddle = np.array([[px, self.paddle_row]])
        in_play = ram[self.ball_y] > 0 and 20.0 < by < 196.0
        if not in_play:
            self.prev_action = FIRE if rng.random() < 0.8 else NOOP
            return Decision(self.prev_action, 0.0, paddle, np.ones(1))
        if rng.random() < 0.15:
            action = self.prev_action  # a moment's lag: keep doing what it did
        elif bx > px + 4:
            action = RIGHT
        elif bx < px - 4:
            action = LEFT
        else:
            action = NOOP
        self.prev_action = action
        low = float(np.clip((by - 100.0) / 90.0, 0.0, 1.0))
        far = float(np.clip((abs(bx - px) - 6.0) / 16.0, 0.0, 1.0))
        w_ball = 0.8 - 0.3 * low
        return Decision(
            action,
            float(np.sqrt(low * far)),
            np.array([[bx, by], [px, self.paddle_row]]),
            np.array([w_ball, 1 - w_ball]),
        )


class MsPacmanDemonstrator:
    """Greedy over the four directions: away from the nearest ghost, towards the nearest
    pellet, blocked directions excluded, a small bonus for keeping its direction.

    Difficulty: d = max(near, 0.42 * junction), near = clip(1 - (ghost_dist - 10) / 36, 0, 1)
    with ghost_dist the distance in frame pixels to the nearest ghost outside the ghost house,
    junction = three or more open directions. While Ms. Pac-Man cannot move (the opening tune,
    a death) there is nothing to decide and d = 0. Gaze: Ms. Pac-Man and the nearest ghost,
    more on the ghost as it nears.
    """

    folder = "ms_pacman"
    player_x, player_y = 10, 16
    ghosts_x, ghosts_y = slice(6, 10), slice(12, 16)
    maze_rgb = (228, 111, 111)  # walls and pellets of the first maze
    player_rgb = (210, 164, 74)  # Ms. Pac-Man's sprite
    # the ghosts' colours in ALE's MsPacman, frightened blue and flashing white among them
    ghost_rgb = ((200, 72, 72), (198, 89, 179), (180, 122, 48), (84, 184, 153), (66, 114, 194),
                 (214, 214, 214))  # fmt: skip
    maze_rows = 172  # below it: score and lives
    # Ghost house in frame pixels (ghosts wait there at (74..86, 79..90)); not a threat.
    house_x, house_y = (64.0, 96.0), (74.0, 94.0)
    moves = {UP: (0, -1), RIGHT: (1, 0), LEFT: (-1, 0), DOWN: (0, 1)}

    def __init__(self) -> None:
        self.heading = LEFT
        self.prev_pac: np.ndarray | None = None

    def _walls_and_pellets(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rgb = np.array(self.maze_rgb, dtype=np.uint8)
        mask = cv2.inRange(np.ascontiguousarray(frame[: self.maze_rows]), rgb, rgb)
        _, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=4)
        # Pellets are 4×2 px (power pills 28 px); wall pieces are far larger.
        small = stats[:, cv2.CC_STAT_AREA] <= 30
        small[0] = False
        walls = (labels > 0) & ~small[labels]
        return walls, centroids[small]

    def _blocked(self, walls: np.ndarray, cx: float, cy: float, move: tuple[int, int]) -> bool:
        # A 4 px strip just beyond the 7×7 core of the sprite: it agreed with whether Ms.
        # Pac-Man then moved that way in 97 % of 237 random moves made while she could move.
        dx, dy = move
        if dx:
            x0 = int(cx) + dx * 4
            xs = np.arange(x0, x0 + 4 * dx, dx) % ATARI_FRAME_WIDTH
            ys = np.arange(int(cy) - 3, int(cy) + 4)
        else:
            y0 = int(cy) + dy * 4
            ys = np.arange(y0, y0 + 4 * dy, dy)
            xs = np.arange(int(cx) - 3, int(cx) + 4) % ATARI_FRAME_WIDTH
        ys = np.clip(ys, 0, self.maze_rows - 1)
        return bool(walls[np.ix_(ys, xs)].any())

    def decide(self, ram: np.ndarray, frame: np.ndarray, rng: np.random.Generator) -> Decision:
        pac = np.array([float(ram[self.player_x]) - 8.0, float(ram[self.player_y]) + 6.0])
        ghosts = np.stack(
            [ram[self.ghosts_x].astype(float) - 8.0, ram[self.ghosts_y].astype(float) + 6.0], axis=1
        )
        in_house = (
            (ghosts[:, 0] >= self.house_x[0])
            & (ghosts[:, 0] <= self.house_x[1])
            & (ghosts[:, 1] >= self.house_y[0])
            & (ghosts[:, 1] <= self.house_y[1])
        )
        active = ghosts[~in_house] if (~in_house).any() else ghosts
        walls, pellets = self._walls_and_pellets(frame)
        dists = np.linalg.norm(active - pac, axis=1)
        nearest = int(np.argmin(dists))
        open_moves = [a for a, m in self.moves.items() if not self._blocked(walls, *pac, m)]
        candidates = open_moves or list(self.moves)
        scores = []
        for a in candidates:
            ahead = pac + 8.0 * np.array(self.moves[a])
            ghost_term = min(float(np.min(np.linalg.norm(active - ahead, axis=1))), 60.0)
            pellet_term = (
                float(np.min(np.linalg.norm(pellets - ahead, axis=1))) if len(pellets) else 0.0
            )
            scores.append(ghost_term - 0.5 * pellet_term + (3.0 if a == self.heading else 0.0))
        action = candidates[int(np.argmax(scores))]
        if rng.random() < 0.05:
            action = candidates[int(rng.integers(len(candidates)))]
        self.heading = action
        idle = self.prev_pac is not None and bool(np.all(self.prev_pac == pac))
        self.prev_pac = pac
        if idle or (~in_house).sum() == 0:
            return Decision(action, 0.0, pac[None], np.ones(1))
        near = float(np.clip(1.0 - (dists[nearest] - 10.0) / 36.0, 0.0, 1.0))
        junction = len(open_moves) >= 3
        w_ghost = 0.2 + 0.5 * near
        return Decision(
            action,
            max(near, 0.42 if junction else 0.0),
            np.stack([pac, active[nearest]]),
            np.array([1.0 - w_ghost, w_ghost]),
        )


_DEMONSTRATORS = {"breakout": BreakoutDemonstrator, "mspacman": MsPacmanDemonstrator}
_TRIAL_BASE = {"breakout": 150, "mspacman": 155}
# Decisions per trial where `frames` is not given: enough that the default 6 trials' training
# chains (5 of them) hold over 100 hard states. At 500 a trial (seed 0), Breakout's hold 185
# (7.4 %) but MsPacman's only 83 (3.3 %: its demonstrator meets fewer hard states); at 800,
# MsPacman's hold 190 of 4,005 (4.7 %; its validation trial 19 of 801).
DEFAULT_FRAMES = {"breakout": 500, "mspacman": 800}
_SUBJECTS = ("RZ", "KM", "JAW", "ZL")
_MONTHS = ("Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec")


def synth_games() -> list[str]:
    """Games that have a scripted demonstrator."""
    return ["Breakout", "MsPacman"]


def reaction_time_ms(difficulty: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Reaction times for difficulties in [0, 1], by the model of the module docstring."""
    d = np.asarray(difficulty, dtype=np.float64)
    rt = _RT_BASE_MS + _RT_GAIN_MS * d + _RT_NOISE_MS * rng.standard_normal(d.shape)
    lapse = rng.random(d.shape) < _LAPSE_P
    rt = rt + lapse * rng.uniform(*_LAPSE_MS, size=d.shape)
    return np.round(np.maximum(rt, _MIN_RT_MS))


def sample_gaze(decision: Decision, duration_ms: float, rng: np.random.Generator) -> np.ndarray:
    """(K, 2) gaze samples for one decision, x,y in the 160×210 frame, rounded to 0.01 px."""
    n = int(np.clip(round(duration_ms), 1, _MAX_GAZE_SAMPLES))
    order = np.argsort(-decision.weights, kind="stable")
    counts = np.floor(decision.weights[order] / decision.weights.sum() * n).astype(int)
    counts[0] += n - counts.sum()
    chunks = []
    for idx, k in zip(order, counts, strict=True):
        fixation = decision.targets[idx] + rng.normal(0.0, _FIXATION_OFFSET_PX, 2)
        chunks.append(fixation + rng.normal(0.0, _TRACKER_NOISE_PX, (k, 2)))
    xy = np.concatenate(chunks)
    if rng.random() < _OFFSCREEN_P:
        k = int(rng.integers(1, min(5, n) + 1))
        xy[-k:] = [-3.0, ATARI_FRAME_HEIGHT + 7.0] if rng.random() < 0.5 else [-4.5, 30.0]
    return np.round(xy, 2)


@dataclass
class SynthTrialRecord:
    """What the writer recorded for one trial: the label rows (without the final null row)."""

    trial_id: int
    subject_id: str
    load_trial: int
    stem: str
    frame_ids: list[str]
    actions: np.ndarray  # (N,) int
    duration_ms: np.ndarray  # (N,) float
    difficulty: np.ndarray  # (N,) float
    rewards: np.ndarray  # (N,) float
    episode_id: np.ndarray  # (N,) int, -1 where written as null
    gaze: list[np.ndarray]  # N arrays (K, 2) as written, off-screen samples included

    @property
    def hard(self) -> np.ndarray:
        return self.duration_ms > HARD_THRESHOLD_MS


@dataclass
class AtariHeadSynthResult:
    root: Path  # holds meta_data.csv
    game: str  # folder / GameName, e.g. "breakout"
    path: Path  # the <game>/ folder or <game>.zip
    trials: list[SynthTrialRecord]

    @property
    def hard_fraction(self) -> float:
        hard = np.concatenate([t.hard for t in self.trials])
        return float(hard.mean()) if len(hard) else 0.0


def _fmt(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else f"{value:.2f}"


def _play_trial(
    game_key: str,
    trial_id: int,
    subject: str,
    load_trial: int,
    frames: int,
    rng: np.random.Generator,
    env_seed: int,
    frameskip: int,
    repeat_action_probability: float,
    start_state: object | None,
    folder: Path,
) -> tuple[SynthTrialRecord, object, float, int]:
    """Play one trial and write its label file and frames archive into `folder`."""
    env = make_raw_atari_env(game_key, frameskip, repeat_action_probability, True)
    env.reset(seed=env_seed)
    ale = env.unwrapped.ale
    if start_state is not None:
        ale.restoreState(start_state)  # a continued trial starts where its predecessor ended
    demo = _DEMONSTRATORS[game_key]()
    n = int(rng.integers(1_000_000, 10_000_000))
    date = (
        f"{_MONTHS[int(rng.integers(12))]}-{int(rng.integers(1, 29)):02d}-"
        f"{int(rng.integers(8, 20)):02d}-{int(rng.integers(60)):02d}-{int(rng.integers(60)):02d}"
    )
    stem = f"{trial_id}_{subject}_{n}_{date}"
    null_episode = trial_id < 180  # Atari-HEAD: trials before 180 lack episode id and score
    ids, actions, durations, difficulty, rewards, episodes, gazes = [], [], [], [], [], [], []
    episode, score, best = 0, 0.0, 0.0
    lines = [",".join(LABEL_HEADER)]
    with tarfile.open(folder / f"{stem}.tar.bz2", "w:bz2") as archive:

        def add_frame(frame_id: str, rgb: np.ndarray) -> None:
            ok, png = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            if not ok:
                raise RuntimeError("PNG encoding failed")
            info = tarfile.TarInfo(f"{stem}/{frame_id}.png")
            info.size = len(png)
            info.mtime = 0  # fixed, so a seed always writes the same bytes
            archive.addfile(info, io.BytesIO(png.tobytes()))

        # Separate streams: the reaction-time and gaze models never change what is played.
        play_rng, rt_rng, gaze_rng = rng.spawn(3)
        for k in range(1, frames + 1):
            frame = ale.getScreenRGB()
            decision = demo.decide(ale.getRAM(), frame, play_rng)
            duration = float(reaction_time_ms(np.array(decision.difficulty), rt_rng))
            gaze = sample_gaze(decision, duration, gaze_rng)
            frame_id = f"{subject}_{n}_{k}"
            add_frame(frame_id, frame)
            _, reward, terminated, truncated, _ = env.step(decision.action)
            score += float(reward)
            best = max(best, score)
            ep_field = NULL if null_episode else str(episode)
            score_field = NULL if null_episode else _fmt(score)
            gaze_field = ",".join(f"{v:.2f}" for v in gaze.ravel())
            lines.append(
                f"{frame_id},{ep_field},{score_field},{_fmt(duration)},{_fmt(float(reward))},"
                f"{decision.action},{gaze_field}"
            )
            ids.append(frame_id)
            actions.append(decision.action)
            durations.append(duration)
            difficulty.append(decision.difficulty)
            rewards.append(float(reward))
            episodes.append(-1 if null_episode else episode)
            gazes.append(gaze)
            if terminated or truncated:
                env.reset()
                episode, score = episode + 1, 0.0
        # The final frame, seen but not acted on: an all-null label row, as real files end.
        last_id = f"{subject}_{n}_{frames + 1}"
        add_frame(last_id, ale.getScreenRGB())
        lines.append(",".join([last_id] + [NULL] * (len(LABEL_HEADER) - 1)))
    (folder / f"{stem}.txt").write_text("\n".join(lines) + "\n", encoding="utf-8")
    end_state = ale.cloneState()
    env.close()
    record = SynthTrialRecord(
        trial_id=trial_id,
        subject_id=subject,
        load_trial=load_trial,
        stem=stem,
        frame_ids=ids,
        actions=np.array(actions, dtype=np.int64),
        duration_ms=np.array(durations, dtype=np.float64),
        difficulty=np.array(difficulty, dtype=np.float64),
        rewards=np.array(rewards, dtype=np.float64),
        episode_id=np.array(episodes, dtype=np.int64),
        gaze=gazes,
    )
    return record, end_state, best, episode + 1


def write_atari_head_synth(
    out_dir: str | os.PathLike,
    game: str = "Breakout",
    trials: int = 2,
    frames: int | None = None,
    seed: int = 0,
    frameskip: int = 4,
    repeat_action_probability: float = 0.0,
    as_zip: bool = False,
    overwrite: bool = False,
) -> AtariHeadSynthResult:
    """Write `trials` scripted trials of `frames` decisions each in the Atari-HEAD format.

    `out_dir` gets `meta_data.csv` (rows of other games already there are kept) and the game's
    `<game>/` folder, or `<game>.zip` with `as_zip`. Sticky actions default to off so that the
    recorded action is the executed one. `frames=None`: the game's default (DEFAULT_FRAMES).
    Same arguments, same bytes.
    """
    key = normalise_game_name(game)
    if key not in _DEMONSTRATORS:
        raise ValueError(
            f"no synthetic demonstrator for game {game!r}; games with one: {', '.join(synth_games())}"
        )
    frames = DEFAULT_FRAMES[key] if frames is None else frames
    if trials < 1 or frames < 1:
        raise ValueError(f"trials and frames must be >= 1, got trials={trials}, frames={frames}")
    root = Path(out_dir)
    root.mkdir(parents=True, exist_ok=True)
    folder_name = _DEMONSTRATORS[key].folder
    target = root / (folder_name + (".zip" if as_zip else ""))
    for existing in (root / folder_name, root / f"{folder_name}.zip"):
        if existing.exists() and not overwrite:
            raise ValueError(f"{existing} exists; pass overwrite=True to replace it")

    rng = np.random.default_rng(seed)
    records, meta_rows = [], []
    state = None
    with tempfile.TemporaryDirectory(dir=root, prefix=f".{folder_name}-") as tmp:
        folder = Path(tmp) / folder_name
        folder.mkdir()
        for i in range(trials):
            trial_id = _TRIAL_BASE[key] + 31 * i
            load_trial = _TRIAL_BASE[key] if i == 1 else 0
            subject = _SUBJECTS[0] if i <= 1 else _SUBJECTS[i % len(_SUBJECTS)]
            record, end_state, best, n_episodes = _play_trial(
                key,
                trial_id,
                subject,
                load_trial,
                frames,
                np.random.default_rng([seed, i]),
                int(rng.integers(2**31 - 1)),
                frameskip,
                repeat_action_probability,
                state if i == 1 else None,
                folder,
            )
            state = end_state if i == 0 else state
            records.append(record)
            null_episode = trial_id < 180
            meta_rows.append(
                [
                    folder_name,
                    str(trial_id),
                    f" {subject}",  # real meta_data.csv has leading spaces in subject ids
                    str(load_trial),
                    NULL if null_episode else _fmt(best),
                    str(frames + 1),
                    _fmt(float(record.duration_ms.sum())),
                    NULL if null_episode else str(n_episodes),
                    f"{rng.uniform(0.4, 0.9):.2f}",
                    f"{rng.uniform(0.2, 0.5):.2f}",
                    "0",
                    "False",
                    "20",
                ]
            )
        if as_zip:
            staged = Path(tmp) / f"{folder_name}.zip"
            with zipfile.ZipFile(staged, "w") as zf:
                for path in sorted(folder.iterdir()):
                    # Archives are compressed already; label text compresses well.
                    method = (
                        zipfile.ZIP_STORED if path.name.endswith(".bz2") else zipfile.ZIP_DEFLATED
                    )
                    info = zipfile.ZipInfo(
                        f"{folder_name}/{path.name}", date_time=(1980, 1, 1, 0, 0, 0)
                    )
                    info.compress_type = method
                    zf.writestr(info, path.read_bytes())
        else:
            staged = folder
        for existing in (root / folder_name, root / f"{folder_name}.zip"):
            if existing.is_dir():
                shutil.rmtree(existing)
            elif existing.exists():
                existing.unlink()
        os.replace(staged, target)
    _write_meta(root / META_FILE, key, meta_rows)
    return AtariHeadSynthResult(root=root, game=folder_name, path=target, trials=records)


def _write_meta(path: Path, game_key: str, rows: list[list[str]]) -> None:
    """Write meta_data.csv with `rows`, keeping the rows of other games already in it."""
    kept: list[list[str]] = []
    if path.is_file():
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header and tuple(h.strip() for h in header) == META_HEADER:
                kept = [r for r in reader if r and normalise_game_name(r[0]) != game_key]
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(META_HEADER)
        writer.writerows(kept + rows)
    os.replace(tmp, path)


_SYNTH_KEYS = (
    "game",
    "trials",
    "frames",
    "frameskip",
    "repeat_action_probability",
    "as_zip",
    "overwrite",
)


def write_synth_from_config(
    out_dir: str | os.PathLike, node: Any, seed: int, **overrides: Any
) -> AtariHeadSynthResult:
    """write_atari_head_synth with the keys of a conf/atari_synth node (absent keys: defaults)."""
    kwargs = {k: node[k] for k in _SYNTH_KEYS if k in node and node[k] is not None}
    kwargs.update(overrides)
    return write_atari_head_synth(out_dir, seed=int(seed), **kwargs)


# Keys of a synthetic set that change its bytes (as_zip and overwrite only change the layout).
_SYNTH_CONTENT_KEYS = ("game", "trials", "frames", "frameskip", "repeat_action_probability")


def synthetic_root(node: Any, seed: int, cache_dir: str | os.PathLike) -> Path:
    """The synthetic Atari-HEAD set of a conf/atari_synth node and seed, written once under
    `<cache_dir>/atari_head_synth/<key>` and shared by every run with the same settings.

    It is written into a temporary folder and renamed into place, so a concurrent or
    interrupted run never sees a partial set. The same settings write the same bytes, so
    the preprocessing cache built from it is shared as well.
    """
    import uuid

    values = {k: node[k] for k in _SYNTH_CONTENT_KEYS if k in node and node[k] is not None}
    values["game"] = normalise_game_name(str(values.get("game", "Breakout")))
    # a null `frames` is the game's default, named as such so that both spellings share a set
    values["frames"] = values.get("frames", DEFAULT_FRAMES.get(values["game"]))
    values = {k: values[k] for k in _SYNTH_CONTENT_KEYS if k in values}
    key = "-".join(f"{k}{v}" for k, v in values.items()) + f"-seed{int(seed)}-v{SYNTH_VERSION}"
    root = Path(cache_dir) / "atari_head_synth" / key
    if (root / META_FILE).is_file():
        return root
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp = root.parent / f".{key}-{uuid.uuid4().hex[:8]}"
    try:
        write_synth_from_config(tmp, node, seed, as_zip=False, overwrite=False)
        try:
            os.rename(tmp, root)
        except OSError:
            if not (root / META_FILE).is_file():  # not a concurrent run that finished first
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return root
