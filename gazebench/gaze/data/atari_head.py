"""Loader for the Atari-HEAD dataset in its real on-disk format (Zhang et al., AAAI 2020).

Layout of `root`:

    meta_data.csv                    one row per trial, all games
    <game>/  or  <game>.zip          as downloaded; a zip is read in place, never unpacked
        <trial>_<subject>_<n>_<date>.txt        per-frame labels and gaze
        <trial>_<subject>_<n>_<date>.tar.bz2    <stem>/<frame_id>.png, 210×160 RGB

Label rows are `frame_id,episode_id,score,duration(ms),unclipped_reward,action,` followed by
gaze samples `x0,y0,x1,y1,...` (about one per ms, so rows vary in width) in the 160×210 frame,
origin top-left. Any field may be `null`; trials before 180 have no episode id or score; a
file may end with an all-`null` row. Gaze samples off the screen are dropped.

Archives are read as a bz2 tar *stream*: one member at a time, nothing extracted to disk and
no trial held in memory beyond what the caller keeps. Members are checked as tarfile's
"data" filter would (no absolute paths, no "..", no links or devices).
"""

from __future__ import annotations

import abc
import csv
import io
import logging
import os
import posixpath
import re
import tarfile
import zipfile
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import cv2
import numpy as np

from gazebench.envs.atari import ATARI_FRAME_HEIGHT, ATARI_FRAME_WIDTH, NUM_ALE_ACTIONS
from gazebench.gaze.data import DatasetError, ErrorPolicy

logger = logging.getLogger(__name__)

META_FILE = "meta_data.csv"
META_HEADER = (
    "GameName",
    "trial_id",
    "subject_id",
    "load_trial",
    "highest_score",
    "total_frame",
    "total_game_play_time",
    "total_episode",
    "max_error",
    "avg_error",
    "low_sample_rate",
    "frame_averaging",
    "fps",
)
LABEL_HEADER = (
    "frame_id",
    "episode_id",
    "score",
    "duration(ms)",
    "unclipped_reward",
    "action",
    "gaze_positions",
)
NULL = "null"
# TAGIL (and the issue): a reaction time above 60 ms marks a hard state.
HARD_THRESHOLD_MS = 60.0
# Atari-HEAD display: the 160×210 frame was shown at 8x horizontally and 4x vertically
# (1280×840 px), where one visual degree was 44.58 px wide and 28.50 px high (constants of
# the Atari-HEAD/AGIL gaze code: vip_constants.py and sigmaW/sigmaH in its heatmap code).
_DISPLAY_W, _DISPLAY_H = 1280.0, 840.0
_DEG_W_PX, _DEG_H_PX = 44.58, 28.50
_LABEL_SUFFIX = ".txt"
_FRAMES_SUFFIX = ".tar.bz2"
# Exceptions a broken bz2 tar stream (or zip member) raises while it is read.
_STREAM_ERRORS = (tarfile.TarError, EOFError, OSError, zlib.error, zipfile.BadZipFile)


def atari_head_gaze_sigma_px(height: int, width: int) -> tuple[float, float]:
    """(sigma_y, sigma_x) of one visual degree in a height×width gaze map.

    AGIL and the Atari-HEAD code blur gaze maps with a Gaussian of one visual degree; at
    84×84 this is (2.85, 2.93) px.
    """
    return (_DEG_H_PX * height / _DISPLAY_H, _DEG_W_PX * width / _DISPLAY_W)


def normalise_game_name(name: str) -> str:
    """ "MsPacman", "ms_pacman", "ms-pacman" -> "mspacman" (how game names are compared)."""
    return re.sub(r"[^a-z0-9]", "", name.lower())


def ale_game_name(name: str) -> str:
    """A game name in any spelling ("breakout", "ms_pacman", "MsPacman") -> ALE's ("Breakout",
    "MsPacman"), the one spelling configs carry; ValueError naming the known games."""
    from gazebench.envs.atari import atari_env_id

    return atari_env_id(name).removeprefix("ALE/").rsplit("-v", 1)[0]


@dataclass(frozen=True)
class AtariHeadTrial:
    """One trial (a recording session) as listed in meta_data.csv and found in the game folder."""

    trial_id: int
    subject_id: str  # leading spaces of meta_data.csv removed
    game: str  # GameName as in meta_data.csv, e.g. "breakout", "ms_pacman"
    load_trial: int  # trial this one continues (its saved game was loaded); 0 if none
    chain_id: int  # trial_id of the first trial of its load_trial chain
    label_path: str  # shown in messages, e.g. "breakout/100_RZ_3592991_Aug-24-11-44-38.txt"
    frames_path: str  # e.g. "breakout.zip/breakout/100_RZ_3592991_Aug-24-11-44-38.tar.bz2"
    stem: str  # "<trial>_<subject>_<n>_<date>"
    meta_line: int  # line of meta_data.csv
    total_frame: int | None = None
    highest_score: float | None = None
    fps: float | None = None


@dataclass
class AtariHeadLabels:
    """The label rows of one trial, as arrays; null fields are -1 (ints) or NaN (floats)."""

    frame_ids: list[str]
    line_numbers: np.ndarray  # (N,) int32, 1-based lines of the label file
    episode_id: np.ndarray  # (N,) int32
    score: np.ndarray  # (N,) float32
    duration_ms: np.ndarray  # (N,) float32
    unclipped_reward: np.ndarray  # (N,) float32
    action: np.ndarray  # (N,) int16
    gaze_offsets: np.ndarray  # (N+1,) int64: row i's gaze is gaze_xy[offsets[i]:offsets[i+1]]
    gaze_xy: np.ndarray  # (M, 2) float32, on-screen points in the 160×210 frame
    offscreen_dropped: int = 0
    null_rows: int = 0  # all-null rows left out

    def __len__(self) -> int:
        return len(self.frame_ids)

    def gaze(self, i: int) -> np.ndarray:
        """(K, 2) x,y gaze samples of row i."""
        return self.gaze_xy[self.gaze_offsets[i] : self.gaze_offsets[i + 1]]

    def take(self, rows: np.ndarray) -> AtariHeadLabels:
        """The labels of the given rows, in that order."""
        rows = np.asarray(rows, dtype=np.int64)
        counts = np.diff(self.gaze_offsets)[rows]
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        if len(rows):
            point_idx = np.concatenate(
                [np.arange(self.gaze_offsets[r], self.gaze_offsets[r + 1]) for r in rows]
            ).astype(np.int64)
        else:
            point_idx = np.zeros(0, dtype=np.int64)
        return AtariHeadLabels(
            frame_ids=[self.frame_ids[r] for r in rows],
            line_numbers=self.line_numbers[rows],
            episode_id=self.episode_id[rows],
            score=self.score[rows],
            duration_ms=self.duration_ms[rows],
            unclipped_reward=self.unclipped_reward[rows],
            action=self.action[rows],
            gaze_offsets=offsets,
            gaze_xy=self.gaze_xy[point_idx].reshape(-1, 2),
            offscreen_dropped=self.offscreen_dropped,
            null_rows=self.null_rows,
        )


@dataclass
class AtariHeadTrialData:
    """One trial with its frames: the label rows that have a frame, and those frames."""

    trial: AtariHeadTrial
    labels: AtariHeadLabels
    frames: np.ndarray  # (N, ...) as returned by the transform; (N, 210, 160, 3) RGB by default


class _GameStorage(abc.ABC):
    """Files of one game, in a folder or a zip; names are basenames."""

    display: str

    @abc.abstractmethod
    def names(self) -> list[str]: ...

    @abc.abstractmethod
    def open(self, name: str) -> IO[bytes]: ...

    @abc.abstractmethod
    def path_of(self, name: str) -> str: ...

    @abc.abstractmethod
    def signature(self, name: str) -> tuple: ...

    def close(self) -> None:  # noqa: B027 (a folder has nothing to close; a zip overrides it)
        return None


class _FolderStorage(_GameStorage):
    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.display = folder.name + "/"
        self._names = sorted(p.name for p in folder.iterdir() if p.is_file())

    def names(self) -> list[str]:
        return self._names

    def open(self, name: str) -> IO[bytes]:
        return open(self.folder / name, "rb")

    def path_of(self, name: str) -> str:
        return f"{self.folder.name}/{name}"

    def signature(self, name: str) -> tuple:
        st = os.stat(self.folder / name)
        return (str((self.folder / name).resolve()), st.st_size, st.st_mtime_ns)


class _ZipStorage(_GameStorage):
    def __init__(self, zip_path: Path) -> None:
        self.zip_path = zip_path
        self.display = zip_path.name
        try:
            self.zf = zipfile.ZipFile(zip_path)
        except (zipfile.BadZipFile, OSError) as exc:
            raise DatasetError(f"{zip_path.name}: not a readable zip file ({exc})") from exc
        self.members: dict[str, zipfile.ZipInfo] = {}
        for info in self.zf.infolist():
            base = posixpath.basename(info.filename)
            if info.is_dir() or not base or base.startswith("._"):
                continue  # folders and macOS resource forks
            if base in self.members:
                raise DatasetError(
                    f"{zip_path.name}: {base!r} appears twice ({self.members[base].filename} "
                    f"and {info.filename})"
                )
            self.members[base] = info
        st = os.stat(zip_path)
        self._zip_sig = (str(zip_path.resolve()), st.st_size, st.st_mtime_ns)

    def names(self) -> list[str]:
        return sorted(self.members)

    def open(self, name: str) -> IO[bytes]:
        return self.zf.open(self.members[name])

    def path_of(self, name: str) -> str:
        return f"{self.zip_path.name}/{self.members[name].filename}"

    def signature(self, name: str) -> tuple:
        info = self.members[name]
        return (*self._zip_sig, info.filename, info.file_size, info.CRC)

    def close(self) -> None:
        self.zf.close()


def _open_game_storage(root: Path, game: str) -> _GameStorage:
    want = normalise_game_name(game)
    folders, zips, seen = [], [], []
    for entry in sorted(root.iterdir()):
        if entry.is_dir() and not entry.name.startswith("."):
            seen.append(entry.name)
            if normalise_game_name(entry.name) == want:
                folders.append(entry)
        elif entry.is_file() and entry.suffix.lower() == ".zip":
            seen.append(entry.name)
            if normalise_game_name(entry.stem) == want:
                zips.append(entry)
    if folders:
        return _FolderStorage(folders[0])
    if zips:
        return _ZipStorage(zips[0])
    found = ", ".join(seen) if seen else "nothing"
    raise DatasetError(
        f"{root}: no '{game}/' folder or '{game}.zip' for game {game!r} (found: {found})"
    )


def _parse_int(value: str) -> int:
    try:
        return int(value)
    except ValueError:
        as_float = float(value)  # "3.0" is an integer written as a float
        if not as_float.is_integer():
            raise
        return int(as_float)


def _check_member(member: tarfile.TarInfo, where: str) -> None:
    """Refuse what tarfile's "data" extraction filter refuses (Python 3.12 / PEP 706)."""
    name = member.name
    parts = name.replace("\\", "/").split("/")
    unsafe = (
        name.startswith(("/", "\\"))
        or re.match(r"^[A-Za-z]:", name) is not None
        or ".." in parts
        or not (member.isfile() or member.isdir())
    )
    if not unsafe and hasattr(tarfile, "data_filter"):
        try:
            tarfile.data_filter(member, "/nonexistent-gazebench-dest")
        except tarfile.FilterError:
            unsafe = True
    if unsafe:
        raise DatasetError(
            f"{where}: unsafe archive member {name!r} (absolute path, '..', link or device); "
            "refusing to read the archive"
        )


def decode_png(data: bytes, where: str) -> np.ndarray:
    """PNG bytes -> (H, W, 3) uint8 RGB; DatasetError naming `where` if it does not decode."""
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR_RGB)
    if image is None:
        raise DatasetError(f"{where}: not a readable PNG image")
    return image


class AtariHeadDataset:
    """The trials of one game under an Atari-HEAD root, and readers for their labels and frames.

    `on_error="skip"` turns a malformed label row or a missing/corrupt frame into a logged
    warning; `skipped` counts the rows and frames left out. A wrong header or an unsafe archive
    always raises `DatasetError`.

    A partial download loads: trials that meta_data.csv lists but that have neither a label
    file nor a frames archive are left out with one warning (`absent_trials` counts them). A
    trial with only one of its two files follows `on_error`; a game with no trial present at
    all is an error.
    """

    def __init__(self, root: str | os.PathLike, game: str, on_error: str = "raise") -> None:
        self.root = Path(root)
        self.errors = ErrorPolicy(on_error, logger)
        self.on_error = on_error
        meta_path = self.root / META_FILE
        if not meta_path.is_file():
            raise DatasetError(
                f"{meta_path}: file not found (an Atari-HEAD root holds {META_FILE} and "
                "<game>/ or <game>.zip)"
            )
        self.storage = _open_game_storage(self.root, game)
        self.game_query = game
        self.absent_trials = 0
        try:
            self.trials = self._read_meta(meta_path)
            if not self.trials:
                raise DatasetError(
                    f"{META_FILE}: no trial of game {game!r} has files in {self.storage.display}"
                    f" ({self.absent_trials} listed there)"
                )
        except BaseException:
            self.storage.close()
            raise
        self.game = self.trials[0].game

    # -- bookkeeping -----------------------------------------------------------------------

    @property
    def skipped(self) -> int:
        """Rows and frames left out under on_error="skip"."""
        return self.errors.skipped

    def close(self) -> None:
        self.storage.close()

    def __enter__(self) -> AtariHeadDataset:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def source_signature(self, trial: AtariHeadTrial) -> tuple:
        """What identifies the trial's input files (path, size, mtime; zip member CRC)."""
        return (
            self.storage.signature(trial.stem + _LABEL_SUFFIX),
            self.storage.signature(trial.stem + _FRAMES_SUFFIX),
        )

    # -- meta_data.csv ---------------------------------------------------------------------

    def _read_meta(self, meta_path: Path) -> list[AtariHeadTrial]:
        want = normalise_game_name(self.game_query)
        names = self.storage.names()
        rows: list[tuple[int, dict[str, str]]] = []
        with open(meta_path, "rb") as raw:
            reader = csv.reader(Utf8Lines(raw, META_FILE, newline=""))
            header = next(reader, None)
            got = tuple(h.strip() for h in header) if header else ()
            if got != META_HEADER:
                raise DatasetError(
                    f"{META_FILE} line 1: header is {','.join(got)!r}, expected {','.join(META_HEADER)!r}"
                )
            for fields in reader:
                line = reader.line_num
                if not any(f.strip() for f in fields):
                    continue
                if len(fields) != len(META_HEADER):
                    self.errors.handle(
                        f"{META_FILE} line {line}: expected {len(META_HEADER)} fields, got {len(fields)}"
                    )
                    continue
                record = {k: v.strip() for k, v in zip(META_HEADER, fields, strict=True)}
                if normalise_game_name(record["GameName"]) == want:
                    rows.append((line, record))

        parsed: list[tuple[int, dict[str, str], int, int]] = []
        for line, record in rows:
            try:
                trial_id = _parse_int(record["trial_id"])
            except ValueError:
                self.errors.handle(
                    f"{META_FILE} line {line}: trial_id={record['trial_id']!r} is not an integer"
                )
                continue
            load_raw = record["load_trial"]
            try:
                load_trial = 0 if load_raw in ("", NULL) else _parse_int(load_raw)
            except ValueError:
                self.errors.handle(
                    f"{META_FILE} line {line}: load_trial={load_raw!r} is not an integer"
                )
                continue
            parsed.append((line, record, trial_id, load_trial))

        ids = [p[2] for p in parsed]
        for line, _, trial_id, _ in parsed:
            if ids.count(trial_id) > 1:
                raise DatasetError(f"{META_FILE} line {line}: trial_id {trial_id} is listed twice")

        found: list[tuple[int, dict[str, str], int, int, str]] = []
        absent: list[int] = []
        for line, record, trial_id, load_trial in parsed:
            labels = [
                n for n in names if n.startswith(f"{trial_id}_") and n.endswith(_LABEL_SUFFIX)
            ]
            archives = [
                n for n in names if n.startswith(f"{trial_id}_") and n.endswith(_FRAMES_SUFFIX)
            ]
            if not labels and not archives:
                absent.append(trial_id)  # not downloaded: a partial download loads the rest
                continue
            if len(labels) != 1:
                what = "no label file" if not labels else f"{len(labels)} label files"
                self.errors.handle(
                    f"{META_FILE} line {line}: trial {trial_id} has {what} "
                    f"'{trial_id}_*{_LABEL_SUFFIX}' in {self.storage.display}"
                )
                continue
            stem = labels[0][: -len(_LABEL_SUFFIX)]
            if stem + _FRAMES_SUFFIX not in names:
                self.errors.handle(
                    f"{META_FILE} line {line}: trial {trial_id} has no frames archive "
                    f"'{stem}{_FRAMES_SUFFIX}' in {self.storage.display}"
                )
                continue
            found.append((line, record, trial_id, load_trial, stem))
        self.absent_trials = len(absent)
        if absent and found:
            logger.warning(
                "%s lists %d trial(s) of game %r with no files in %s (a partial download?); "
                "loading the %d present",
                META_FILE,
                len(absent),
                self.game_query,
                self.storage.display,
                len(found),
            )

        chain_of = _chain_roots({t[2]: t[3] for t in found}, {t[2]: t[0] for t in found})
        trials = [
            AtariHeadTrial(
                trial_id=trial_id,
                subject_id=record["subject_id"],
                game=record["GameName"],
                load_trial=load_trial,
                chain_id=chain_of[trial_id],
                label_path=self.storage.path_of(stem + _LABEL_SUFFIX),
                frames_path=self.storage.path_of(stem + _FRAMES_SUFFIX),
                stem=stem,
                meta_line=line,
                total_frame=_optional_int(record["total_frame"]),
                highest_score=_optional_float(record["highest_score"]),
                fps=_optional_float(record["fps"]),
            )
            for line, record, trial_id, load_trial, stem in found
        ]
        # Chains stay together and in playing order: the first trial of a chain, then the
        # trials that loaded it, and so on.
        depth = {
            t.trial_id: _chain_depth(t.trial_id, {u.trial_id: u.load_trial for u in trials})
            for t in trials
        }
        return sorted(trials, key=lambda t: (t.chain_id, depth[t.trial_id], t.trial_id))

    # -- label files -----------------------------------------------------------------------

    def count_label_rows(self, trial: AtariHeadTrial) -> int:
        """A quick upper bound on len(read_labels(trial)): the non-empty, not all-null lines
        after the header, counted without parsing."""
        n = 0
        with self.storage.open(trial.stem + _LABEL_SUFFIX) as raw:
            next(raw, None)
            for line in raw:
                if line.replace(b"null", b"").replace(b",", b"").strip():
                    n += 1
        return n

    def read_labels(self, trial: AtariHeadTrial) -> AtariHeadLabels:
        """Parse the trial's label file. Bad rows raise, or are skipped and counted."""
        where = trial.label_path
        frame_ids: list[str] = []
        lines: list[int] = []
        ints: list[tuple[int, int]] = []
        floats: list[tuple[float, float, float]] = []
        gaze_chunks: list[np.ndarray] = []
        counts: list[int] = []
        seen: dict[str, int] = {}
        offscreen = 0
        null_rows = 0
        with self.storage.open(trial.stem + _LABEL_SUFFIX) as raw:
            text = Utf8Lines(raw, where)
            header = text.readline()
            got = tuple(h.strip() for h in header.strip().split(",")) if header.strip() else ()
            if got != LABEL_HEADER:
                shown = ",".join(got) if got else "empty"
                raise DatasetError(
                    f"{where} line 1: header is {shown!r}, expected {','.join(LABEL_HEADER)!r}"
                )
            for lineno, line in enumerate(text, start=2):
                line = line.strip()
                if not line:
                    continue
                fields = [f.strip() for f in line.split(",")]
                try:
                    row = _parse_label_row(fields)
                except ValueError as exc:
                    self.errors.handle(f"{where} line {lineno}: {exc}")
                    continue
                if row is None:
                    null_rows += 1
                    continue
                frame_id, episode, score, duration, reward, action, xy = row
                if frame_id in seen:
                    self.errors.handle(
                        f"{where} line {lineno}: frame_id {frame_id!r} repeats line {seen[frame_id]}"
                    )
                    continue
                seen[frame_id] = lineno
                inside = (
                    (xy[:, 0] >= 0)
                    & (xy[:, 0] < ATARI_FRAME_WIDTH)
                    & (xy[:, 1] >= 0)
                    & (xy[:, 1] < ATARI_FRAME_HEIGHT)
                )
                offscreen += int(len(xy) - inside.sum())
                xy = xy[inside]
                frame_ids.append(frame_id)
                lines.append(lineno)
                ints.append((episode, action))
                floats.append((score, duration, reward))
                gaze_chunks.append(xy)
                counts.append(len(xy))
        n = len(frame_ids)
        int_arr = np.array(ints, dtype=np.int64).reshape(n, 2)
        float_arr = np.array(floats, dtype=np.float32).reshape(n, 3)
        return AtariHeadLabels(
            frame_ids=frame_ids,
            line_numbers=np.array(lines, dtype=np.int32),
            episode_id=int_arr[:, 0].astype(np.int32),
            score=float_arr[:, 0].copy(),
            duration_ms=float_arr[:, 1].copy(),
            unclipped_reward=float_arr[:, 2].copy(),
            action=int_arr[:, 1].astype(np.int16),
            gaze_offsets=np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64),
            gaze_xy=(
                np.concatenate(gaze_chunks).astype(np.float32)
                if gaze_chunks
                else np.zeros((0, 2), np.float32)
            ),
            offscreen_dropped=offscreen,
            null_rows=null_rows,
        )

    # -- frames ----------------------------------------------------------------------------

    def iter_frame_bytes(
        self, trial: AtariHeadTrial, labels: AtariHeadLabels
    ) -> Iterator[tuple[int, bytes]]:
        """Stream the trial's archive: yield (label row, PNG bytes) in archive order.

        Members that no label row names are passed over. At the end, label rows whose frame
        never came raise `DatasetError` (or are counted under on_error="skip"); the rows not
        yielded are exactly those.
        """
        where = trial.frames_path
        wanted = {fid: i for i, fid in enumerate(labels.frame_ids)}
        found = np.zeros(len(labels), dtype=bool)
        members = 0
        truncated: str | None = None
        with self.storage.open(trial.stem + _FRAMES_SUFFIX) as raw:
            archive = None
            try:
                archive = tarfile.open(fileobj=raw, mode="r|bz2")
                while (member := archive.next()) is not None:
                    archive.members.clear()  # stream mode would keep every TarInfo otherwise
                    members += 1
                    _check_member(member, where)
                    base = posixpath.basename(member.name)
                    if not member.isfile() or not base.endswith(".png"):
                        continue
                    row = wanted.get(base[:-4])
                    if row is None or found[row]:
                        continue
                    fh = archive.extractfile(member)
                    data = fh.read() if fh is not None else b""
                    found[row] = True
                    yield row, data
            except _STREAM_ERRORS as exc:
                truncated = (
                    f"{where}: archive is truncated or corrupt after {members} members ({exc})"
                )
            finally:
                if archive is not None:
                    archive.close()
        missing = np.flatnonzero(~found)
        if truncated is not None:
            self.errors.handle(
                f"{truncated}; {len(missing)} frames missing", count=max(len(missing), 1)
            )
            return
        for row in missing:
            self.errors.handle(
                f"{where}: frame {labels.frame_ids[row]}.png for {trial.label_path} line "
                f"{labels.line_numbers[row]} is missing"
            )

    def iter_frames(
        self, trial: AtariHeadTrial, labels: AtariHeadLabels
    ) -> Iterator[tuple[int, np.ndarray]]:
        """Like `iter_frame_bytes`, with each frame decoded to (210, 160, 3) uint8 RGB."""
        for row, data in self.iter_frame_bytes(trial, labels):
            try:
                image = decode_png(data, f"{trial.frames_path}: member {labels.frame_ids[row]}.png")
            except DatasetError as exc:
                self.errors.handle(str(exc))
                continue
            yield row, image

    def read_trial(
        self,
        trial: AtariHeadTrial,
        transform: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> AtariHeadTrialData:
        """Labels and frames of one trial, in label order, keeping only rows with a frame.

        `transform` maps each RGB frame to what is kept (e.g. `preprocess_frame`), so memory
        holds transformed frames only. Without it the full RGB frames are kept: fine for
        small trials and tests, not for a real trial of tens of thousands of frames.
        """
        labels = self.read_labels(trial)
        frames: dict[int, np.ndarray] = {}
        for row, image in self.iter_frames(trial, labels):
            frames[row] = transform(image) if transform is not None else image
        rows = np.array(sorted(frames), dtype=np.int64)
        stacked = (
            np.stack([frames[r] for r in rows])
            if len(rows)
            else np.zeros((0, ATARI_FRAME_HEIGHT, ATARI_FRAME_WIDTH, 3), np.uint8)
        )
        return AtariHeadTrialData(trial=trial, labels=labels.take(rows), frames=stacked)


class Utf8Lines:
    """The lines of a binary stream read as UTF-8 text (a BOM is dropped); bytes that are not
    UTF-8 raise DatasetError naming the file and line, not UnicodeDecodeError."""

    def __init__(self, raw: IO[bytes], where: str, newline: str | None = None) -> None:
        self._text = io.TextIOWrapper(raw, encoding="utf-8-sig", newline=newline)
        self._where = where
        self._line = 0

    def readline(self) -> str:
        try:
            line = self._text.readline()
        except UnicodeDecodeError as e:
            raise DatasetError(
                f"{self._where}: not UTF-8 text at or after line {self._line + 1} ({e.reason})"
            ) from None
        self._line += 1
        return line

    def __iter__(self) -> Utf8Lines:
        return self

    def __next__(self) -> str:
        line = self.readline()
        if not line:
            raise StopIteration
        return line


def _parse_label_row(
    fields: list[str],
) -> tuple[str, int, float, float, float, int, np.ndarray] | None:
    """One label row -> values; None for an all-null row; ValueError with the reason."""
    if len(fields) < len(LABEL_HEADER):
        raise ValueError(
            f"expected at least {len(LABEL_HEADER)} fields ({','.join(LABEL_HEADER)}), got {len(fields)}"
        )
    if all(f in (NULL, "") for f in fields):
        return None
    frame_id = fields[0]
    if frame_id in (NULL, ""):
        raise ValueError("frame_id is null in a row with other values")

    def number(name: str, value: str, integer: bool) -> float:
        if value in (NULL, ""):
            return -1 if integer else float("nan")
        try:
            return _parse_int(value) if integer else float(value)
        except ValueError:
            kind = "an integer" if integer else "a number"
            raise ValueError(f"{name}={value!r} is not {kind}") from None

    episode = int(number("episode_id", fields[1], True))
    score = number("score", fields[2], False)
    duration = number("duration(ms)", fields[3], False)
    if duration < 0:
        raise ValueError(f"duration(ms)={fields[3]!r} is negative")
    reward = number("unclipped_reward", fields[4], False)
    action = int(number("action", fields[5], True))
    if fields[5] not in (NULL, "") and not 0 <= action < NUM_ALE_ACTIONS:
        raise ValueError(
            f"action={fields[5]!r} is outside the ALE actions 0..{NUM_ALE_ACTIONS - 1}"
        )

    gaze = fields[6:]
    if len(gaze) == 1 and gaze[0] in (NULL, ""):
        return frame_id, episode, score, duration, reward, action, np.zeros((0, 2), np.float32)
    if len(gaze) % 2:
        raise ValueError(
            f"gaze_positions has an odd number of values ({len(gaze)}); expected x0,y0,x1,y1,..."
        )
    try:
        xy = np.array(gaze, dtype=np.float64)
    except ValueError:
        values = []
        for col, value in enumerate(gaze, start=len(LABEL_HEADER)):
            if value in (NULL, ""):
                values.append(float("nan"))  # a null sample; dropped with off-screen ones
                continue
            try:
                values.append(float(value))
            except ValueError:
                raise ValueError(
                    f"gaze_positions value {value!r} (column {col}) is not a number"
                ) from None
        xy = np.array(values, dtype=np.float64)
    return frame_id, episode, score, duration, reward, action, xy.reshape(-1, 2)


def _optional_int(value: str) -> int | None:
    try:
        return _parse_int(value)
    except ValueError:
        return None


def _optional_float(value: str) -> float | None:
    try:
        return float(value)
    except ValueError:
        return None


def _chain_depth(trial_id: int, parent_of: dict[int, int]) -> int:
    depth, seen = 0, {trial_id}
    while parent_of.get(trial_id, 0) in parent_of and parent_of[trial_id] not in seen:
        trial_id = parent_of[trial_id]
        seen.add(trial_id)
        depth += 1
    return depth


def _chain_roots(parent_of: dict[int, int], line_of: dict[int, int]) -> dict[int, int]:
    """trial_id -> trial_id of the first trial of its load_trial chain.

    A load_trial that names no trial of this game starts a new chain (its predecessor is not
    in the data); a cycle is a corrupt meta_data.csv.
    """
    roots = {}
    for trial_id in parent_of:
        node, path = trial_id, [trial_id]
        while parent_of[node] in parent_of and parent_of[node] != 0:
            node = parent_of[node]
            if node in path:
                raise DatasetError(
                    f"{META_FILE} line {line_of[trial_id]}: load_trial chain of trial "
                    f"{trial_id} loops back to trial {node}"
                )
            path.append(node)
        roots[trial_id] = node
    return roots


def split_trials(
    trials: Sequence[AtariHeadTrial], val_fraction: float, seed: int
) -> tuple[list[AtariHeadTrial], list[AtariHeadTrial]]:
    """Split trials into (train, val) by whole load_trial chains, about val_fraction of trials.

    A chain is one continued game, so splitting it would leak its states into validation.
    With val_fraction > 0 and at least two chains, val gets at least one chain and train
    keeps at least one.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    chains: dict[int, list[AtariHeadTrial]] = {}
    for t in trials:
        chains.setdefault(t.chain_id, []).append(t)
    chain_ids = list(chains)
    order = np.random.default_rng(seed).permutation(len(chain_ids))
    target = val_fraction * len(trials)
    val_chains: set[int] = set()
    n_val = 0
    for idx in order:
        if val_fraction == 0 or len(val_chains) == len(chain_ids) - 1:
            break  # train keeps at least one chain
        cid = chain_ids[idx]
        if val_chains and n_val + len(chains[cid]) > target:
            continue  # would overshoot; a shorter chain may still fit
        val_chains.add(cid)
        n_val += len(chains[cid])
        if n_val >= target:
            break
    train = [t for t in trials if t.chain_id not in val_chains]
    val = [t for t in trials if t.chain_id in val_chains]
    return train, val
