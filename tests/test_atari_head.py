"""Atari-HEAD: the loader on hand-written files in the real format, the synthetic writer,
chain-level splits, bad input, and the preprocessing cache."""

from __future__ import annotations

import io
import logging
import os
import tarfile
import zipfile
from pathlib import Path

import cv2
import numpy as np
import pytest

from gazebench.envs.atari import preprocess_frame
from gazebench.gaze.data import DatasetError
from gazebench.gaze.data import atari_cache as cache_mod
from gazebench.gaze.data.atari_cache import AtariPreprocessSettings, load_or_build_cache
from gazebench.gaze.data.atari_head import (
    META_HEADER,
    AtariHeadDataset,
    AtariHeadTrial,
    split_trials,
)
from gazebench.gaze.data.atari_synth import reaction_time_ms, write_atari_head_synth
from gazebench.gaze.flow import farneback_flow

LABEL_HEADER_LINE = "frame_id,episode_id,score,duration(ms),unclipped_reward,action,gaze_positions"
STEM_100 = "100_RZ_1234567_Aug-01-10-00-00"
STEM_101 = "101_RZ_1234568_Aug-01-10-20-00"
STEM_205 = "205_KM_7654321_Sep-12-14-03-59"

# Trials 100 and 101 are before 180 (no episode id or score) and 101 continues 100; 100 ends
# with an all-null row, 205 with a row whose fields but the frame id are null. Rows differ
# in width; some gaze points are off the 160×210 screen.
LABELS = {
    STEM_100: [
        LABEL_HEADER_LINE,
        "RZ_1234567_1,null,null,50,0,1,80.5,100.25,81.0,101.0",
        "RZ_1234567_2,null,null,null,0,3,null",
        "RZ_1234567_3,null,null,70,0,4,10.0,20.0,-5.0,30.0,170.0,50.0,12.0,22.0",
        "null,null,null,null,null,null,null",
    ],
    STEM_101: [
        LABEL_HEADER_LINE,
        "RZ_1234568_1,null,null,40,0,0,5.5,6.5",
        "RZ_1234568_2,null,null,61,0,12,7.0,8.0,7.5,8.5,159.9,209.9",
    ],
    STEM_205: [
        LABEL_HEADER_LINE,
        "KM_7654321_1,0,0,45,0,0,50.0,60.0",
        "KM_7654321_2,0,4,65.5,4,11,52,61,53,62,54,63",
        "KM_7654321_3,1,0,30,0,null,55,64",
        "KM_7654321_4,null,null,null,null,null,null",
    ],
}
META_ROWS = [
    "breakout,100, RZ,0,12,3,180000,null,0.6,0.3,0,False,20",
    "breakout,101, RZ,100,15,2,150000,null,0.5,0.3,0,False,20",
    "breakout,205,  KM,0,30,4,200000,2,0.7,0.4,0,False,20",
    "ms_pacman,300, JAW,0,900,10,600000,3,0.5,0.2,0,False,20",  # another game, no files here
]


def _frame(value: int) -> np.ndarray:
    """A 210×160 RGB frame that identifies itself: uniform grey `value`, one red pixel."""
    rgb = np.full((210, 160, 3), value, np.uint8)
    rgb[0, 0] = (255, 0, 0)
    return rgb


def _png(rgb: np.ndarray) -> bytes:
    return cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))[1].tobytes()


def _frame_ids(stem: str) -> list[str]:
    return [ln.split(",")[0] for ln in LABELS[stem][1:] if not ln.startswith("null")]


def _tar_bytes(stem: str, drop: str | None = None, extra: dict[str, bytes] | None = None) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:bz2") as tf:
        ids = _frame_ids(stem)
        members = [(f"{stem}/{fid}.png", _png(_frame(10 * (i + 1)))) for i, fid in enumerate(ids)]
        members = members[::-1]  # archive order need not be label order
        members.append((f"{stem}/not_a_labelled_frame.png", _png(_frame(3))))
        members += list((extra or {}).items())
        for name, data in members:
            if drop and name.endswith(f"/{drop}.png"):
                continue
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tf.addfile(info, io.BytesIO(data))
    return buf.getvalue()


def write_fixture(root: Path, as_zip: bool = False, labels: dict | None = None, **tar_kw) -> Path:
    """Hand-written Atari-HEAD root: meta_data.csv and breakout/ (or breakout.zip)."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "meta_data.csv").write_text(",".join(META_HEADER) + "\n" + "\n".join(META_ROWS) + "\n")
    files = {}
    for stem, lines in (labels or LABELS).items():
        files[f"{stem}.txt"] = ("\n".join(lines) + "\n").encode()
        files[f"{stem}.tar.bz2"] = _tar_bytes(stem, **tar_kw)
    if as_zip:
        with zipfile.ZipFile(root / "breakout.zip", "w") as zf:
            for name, data in files.items():
                zf.writestr(f"breakout/{name}", data)
    else:
        (root / "breakout").mkdir()
        for name, data in files.items():
            (root / "breakout" / name).write_bytes(data)
    return root


@pytest.mark.parametrize("as_zip", [False, True])
def test_loader_reads_the_real_format(tmp_path: Path, as_zip: bool) -> None:
    root = write_fixture(tmp_path / "atari_head", as_zip=as_zip)
    before = sorted(p.name for p in root.rglob("*"))
    with AtariHeadDataset(root, "Breakout") as ds:
        assert [t.trial_id for t in ds.trials] == [100, 101, 205]
        t100, t101, t205 = ds.trials
        assert [t.subject_id for t in ds.trials] == ["RZ", "RZ", "KM"]  # leading spaces gone
        assert (t101.load_trial, t101.chain_id, t100.chain_id, t205.chain_id) == (
            100,
            100,
            100,
            205,
        )
        assert t205.label_path.endswith(f"{STEM_205}.txt")
        assert t205.label_path.startswith("breakout.zip/" if as_zip else "breakout/")

        lb = ds.read_labels(t100)
        assert lb.frame_ids == _frame_ids(STEM_100) and lb.null_rows == 1
        assert list(lb.line_numbers) == [2, 3, 4]
        assert list(lb.action) == [1, 3, 4]
        assert list(lb.episode_id) == [-1, -1, -1] and np.isnan(lb.score).all()
        assert lb.duration_ms[0] == 50 and np.isnan(lb.duration_ms[1]) and lb.duration_ms[2] == 70
        assert np.allclose(lb.gaze(0), [[80.5, 100.25], [81.0, 101.0]])
        assert len(lb.gaze(1)) == 0
        assert np.allclose(lb.gaze(2), [[10.0, 20.0], [12.0, 22.0]])  # 2 off-screen dropped
        assert lb.offscreen_dropped == 2

        lb205 = ds.read_labels(t205)
        assert list(lb205.episode_id) == [0, 0, 1, -1]
        assert lb205.score[1] == 4 and lb205.duration_ms[1] == pytest.approx(65.5)
        assert list(lb205.action) == [0, 11, -1, -1]
        assert [len(lb205.gaze(i)) for i in range(4)] == [1, 3, 1, 0]

        data = ds.read_trial(t205)
        assert data.frames.shape == (4, 210, 160, 3)
        # Frames come back in label order although the archive lists them reversed.
        assert [int(f[5, 5, 1]) for f in data.frames] == [10, 20, 30, 40]
        assert tuple(data.frames[0, 0, 0]) == (255, 0, 0)  # RGB, not BGR
        assert ds.skipped == 0
    # Nothing was unpacked next to the data.
    assert sorted(p.name for p in root.rglob("*")) == before


def _trial(trial_id: int, chain_id: int) -> AtariHeadTrial:
    return AtariHeadTrial(trial_id, "S", "breakout", 0, chain_id, "l", "f", str(trial_id), 2)


def test_split_keeps_chains_whole() -> None:
    chains = {1: [1, 2, 3], 4: [4], 5: [5, 6], 7: [7], 8: [8, 9], 10: [10], 11: [11, 12]}
    trials = [_trial(t, c) for c, ts in chains.items() for t in ts]
    seen_val = set()
    for seed in range(20):
        train, val = split_trials(trials, 0.25, seed)
        assert train and val and len(train) + len(val) == len(trials)
        train_chains = {t.chain_id for t in train}
        val_chains = {t.chain_id for t in val}
        assert not train_chains & val_chains
        for chain, ids in chains.items():
            side = train if chain in train_chains else val
            assert {t.trial_id for t in side} >= set(ids)
        assert 1 <= len(val) <= 5
        seen_val |= val_chains
    assert len(seen_val) > 3  # the seed decides which chains go to val
    assert split_trials(trials, 0.0, 0) == (trials, [])
    assert split_trials(trials, 0.3, 7) == split_trials(trials, 0.3, 7)


def _error(root: Path, game: str = "breakout", read: str = "labels", trial: int = 0) -> str:
    with pytest.raises(DatasetError) as err:
        with AtariHeadDataset(root, game) as ds:
            if read == "labels":
                ds.read_labels(ds.trials[trial])
            else:
                ds.read_trial(ds.trials[trial])
    message = str(err.value)
    assert "\n" not in message
    assert isinstance(err.value, ValueError)  # the CLI turns ValueError into exit 2
    return message


def test_missing_meta_data_csv(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "r")
    (root / "meta_data.csv").unlink()
    message = _error(root)
    assert "meta_data.csv" in message and "not found" in message


def test_wrong_label_header(tmp_path: Path) -> None:
    labels = dict(LABELS)
    labels[STEM_100] = ["frame,episode,score,duration,reward,action,gaze"] + LABELS[STEM_100][1:]
    message = _error(write_fixture(tmp_path / "r", labels=labels))
    assert message.startswith(f"breakout/{STEM_100}.txt line 1: header is ")
    assert "frame_id,episode_id" in message


def test_non_numeric_action_names_file_and_line(tmp_path: Path) -> None:
    labels = dict(LABELS)
    labels[STEM_100] = list(LABELS[STEM_100])
    labels[STEM_100][2] = "RZ_1234567_2,null,null,null,0,abc,null"
    message = _error(write_fixture(tmp_path / "r", labels=labels))
    assert message == f"breakout/{STEM_100}.txt line 3: action='abc' is not an integer"


@pytest.mark.parametrize(
    "row, reason",
    [
        ("RZ_1234567_2,null,null", "expected at least 7 fields"),
        ("RZ_1234567_2,null,null,40,0,2,1.0,2.0,3.0", "odd number of values"),
        ("RZ_1234567_2,null,null,40,0,2,1.0,x", "gaze_positions value 'x'"),
        ("RZ_1234567_2,null,null,40,0,99,null", "action='99' is outside"),
        ("RZ_1234567_1,null,null,40,0,2,null", "repeats line 2"),
    ],
)
def test_malformed_rows(tmp_path: Path, row: str, reason: str) -> None:
    labels = dict(LABELS)
    labels[STEM_100] = list(LABELS[STEM_100])
    labels[STEM_100][2] = row
    message = _error(write_fixture(tmp_path / "r", labels=labels))
    assert message.startswith(f"breakout/{STEM_100}.txt line 3: ") and reason in message


def test_truncated_archive(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "r")
    path = root / "breakout" / f"{STEM_205}.tar.bz2"
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    message = _error(root, read="frames", trial=2)
    assert message.startswith(f"breakout/{STEM_205}.tar.bz2: archive is truncated or corrupt")


def test_missing_frame_names_archive_frame_and_label_line(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "r", drop="KM_7654321_3")
    message = _error(root, read="frames", trial=2)
    assert message == (
        f"breakout/{STEM_205}.tar.bz2: frame KM_7654321_3.png for "
        f"breakout/{STEM_205}.txt line 4 is missing"
    )


@pytest.mark.parametrize("name", ["../escape.png", "/abs/KM_7654321_1.png"])
def test_unsafe_archive_members_are_refused(tmp_path: Path, name: str) -> None:
    root = write_fixture(tmp_path / "r", extra={name: _png(_frame(1))})
    message = _error(root, read="frames", trial=2)
    assert "unsafe archive member" in message and name in message


def test_missing_game_folder_and_missing_trial_files(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "r")
    assert "no 'space_invaders/' folder" in _error(root, game="space_invaders")
    (root / "breakout" / f"{STEM_101}.tar.bz2").unlink()
    message = _error(root)
    assert message.startswith("meta_data.csv line 3: trial 101 has no frames archive")


def test_skip_counts_and_warns(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    labels = dict(LABELS)
    labels[STEM_205] = list(LABELS[STEM_205])
    labels[STEM_205][1] = "KM_7654321_1,0,0,45,0,abc,50.0,60.0"
    root = write_fixture(tmp_path / "r", labels=labels, drop="KM_7654321_3")
    with (
        caplog.at_level(logging.WARNING),
        AtariHeadDataset(root, "breakout", on_error="skip") as ds,
    ):
        data = ds.read_trial(ds.trials[2])
        assert ds.skipped == 2  # the bad row and the missing frame
        assert data.labels.frame_ids == ["KM_7654321_2", "KM_7654321_4"]
        assert [int(f[5, 5, 1]) for f in data.frames] == [20, 40]
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert any("line 2: action='abc'" in w for w in warnings)
    assert any("KM_7654321_3.png" in w for w in warnings)
    with pytest.raises(ValueError, match="on_error"):
        AtariHeadDataset(root, "breakout", on_error="ignore")


# -- synthetic writer ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def breakout_synth(tmp_path_factory: pytest.TempPathFactory):
    return write_atari_head_synth(
        tmp_path_factory.mktemp("synth") / "data", game="Breakout", trials=3, frames=40, seed=3
    )


def test_unknown_game_for_the_writer(tmp_path: Path) -> None:
    with pytest.raises(ValueError) as err:
        write_atari_head_synth(tmp_path, game="Pong")
    assert "'Pong'" in str(err.value) and "Breakout, MsPacman" in str(err.value)


def test_writer_loader_round_trip(breakout_synth) -> None:
    synth = breakout_synth
    assert (synth.root / "meta_data.csv").is_file() and synth.path.name == "breakout"
    with AtariHeadDataset(synth.root, "breakout") as ds:
        assert [t.trial_id for t in ds.trials] == [r.trial_id for r in synth.trials]
        assert ds.trials[1].load_trial == ds.trials[0].trial_id == ds.trials[1].chain_id
        assert ds.trials[2].chain_id == ds.trials[2].trial_id  # its own chain
        for trial, rec in zip(ds.trials, synth.trials, strict=True):
            data = ds.read_trial(trial)
            lb = data.labels
            n = len(rec.frame_ids)
            assert len(lb) == n + 1 and lb.action[n] == -1  # + the final all-null row
            assert lb.frame_ids[:n] == rec.frame_ids
            assert np.array_equal(lb.action[:n], rec.actions)
            assert np.array_equal(lb.duration_ms[:n], rec.duration_ms.astype(np.float32))
            assert np.array_equal(lb.episode_id[:n], rec.episode_id)
            for i in range(n):
                written = rec.gaze[i]
                on = (written[:, 0] >= 0) & (written[:, 0] < 160)
                on &= (written[:, 1] >= 0) & (written[:, 1] < 210)
                assert np.allclose(lb.gaze(i), written[on], atol=1e-3)
            assert data.frames.shape == (n + 1, 210, 160, 3)
        assert ds.trials[0].trial_id < 180 and (ds.read_labels(ds.trials[0]).episode_id == -1).all()
        assert (ds.read_labels(ds.trials[1]).episode_id[:-1] >= 0).all()


def test_writer_is_deterministic_and_writes_zip(tmp_path: Path) -> None:
    a = write_atari_head_synth(tmp_path / "a", game="MsPacman", trials=1, frames=15, seed=5)
    b = write_atari_head_synth(
        tmp_path / "b", game="ms_pacman", trials=1, frames=15, seed=5, as_zip=True
    )
    assert a.path.name == "ms_pacman" and b.path.name == "ms_pacman.zip"
    with zipfile.ZipFile(b.path) as zf:
        for p in sorted(a.path.iterdir()):
            assert zf.read(f"ms_pacman/{p.name}") == p.read_bytes()
    with AtariHeadDataset(b.root, "MsPacman") as ds:
        lb = ds.read_labels(ds.trials[0])
        assert np.array_equal(lb.action[:15], a.trials[0].actions)
    with pytest.raises(ValueError, match="exists"):
        write_atari_head_synth(tmp_path / "a", game="MsPacman", trials=1, frames=5)


@pytest.mark.parametrize("game", ["Breakout", "MsPacman"])
def test_hard_states_are_1_to_10_percent(tmp_path: Path, game: str) -> None:
    synth = write_atari_head_synth(tmp_path, game=game, trials=2, frames=300, seed=0)
    with AtariHeadDataset(synth.root, game) as ds:
        durations = np.concatenate([ds.read_labels(t).duration_ms for t in ds.trials])
    durations = durations[~np.isnan(durations)]
    assert len(durations) == 600
    hard = float((durations > 60).mean())
    assert 0.01 <= hard <= 0.10, hard


def test_reaction_time_model_separates_easy_and_hard() -> None:
    rng = np.random.default_rng(0)
    easy = reaction_time_ms(np.zeros(20000), rng)
    hard = reaction_time_ms(np.ones(20000), rng)
    assert 0.002 < (easy > 60).mean() < 0.01  # attention lapses only
    assert (hard > 60).mean() > 0.85


# -- cache -------------------------------------------------------------------------------


def test_cache_builds_once_and_hits_after(tmp_path: Path, breakout_synth) -> None:
    root, cache = breakout_synth.root, tmp_path / "cache"
    settings = AtariPreprocessSettings(threads=2)
    with AtariHeadDataset(root, "Breakout") as ds:
        arrays = load_or_build_cache(ds, cache, settings)
        labels = [ds.read_labels(t) for t in ds.trials]
        first = ds.read_trial(ds.trials[0])
    assert not arrays.cache_hit
    n = sum(len(lb) for lb in labels)
    assert len(arrays) == n == 3 * 41
    assert arrays.frames.shape == (n, 84, 84) and arrays.frames.dtype == np.uint8
    assert arrays.flow.shape == (n, 2, 84, 84) and arrays.saliency.shape == (n, 84, 84)
    assert isinstance(arrays.frames, np.memmap)
    assert np.array_equal(arrays.frames[5], preprocess_frame(first.frames[5]))
    assert np.array_equal(arrays.action, np.concatenate([lb.action for lb in labels]))
    assert np.array_equal(arrays.valid, arrays.action >= 0)
    sums = arrays.gaze.sum(axis=(1, 2))
    assert np.allclose(sums[arrays.has_gaze], 1.0, atol=1e-4) and not sums[~arrays.has_gaze].any()
    assert 0.0 <= float(arrays.saliency.min()) and float(arrays.saliency.max()) <= 1.0
    # Stacks index the stored frames; at a trial's start they repeat its first frame.
    start = int(arrays.rows_of_trials([breakout_synth.trials[1].trial_id])[0])
    stack = arrays.stacks([start, start + 3])
    assert stack.shape == (2, 4, 84, 84)
    assert all(np.array_equal(stack[0, k], arrays.frames[start]) for k in range(4))
    assert np.array_equal(stack[1], arrays.frames[start : start + 4])
    assert not np.asarray(arrays.flow[start]).any()  # no flow across a trial boundary
    # Flow into each row is Farnebäck from the previous frame, whether it was computed while
    # streaming (rows 1-31, 33-40 of a trial) or afterwards (row 32, across a decode batch).
    for i in (1, 31, 32, 33, start + 1):
        want = farneback_flow(arrays.frames[i - 1], arrays.frames[i]).transpose(2, 0, 1)
        assert np.allclose(arrays.flow[i], want, atol=0.02)

    with AtariHeadDataset(root, "Breakout") as ds:
        again = load_or_build_cache(ds, cache, settings)
        other = load_or_build_cache(ds, cache, AtariPreprocessSettings(flow_mode="magnitude"))
        same_key = load_or_build_cache(ds, cache, AtariPreprocessSettings(threads=1))
    assert again.cache_hit and again.path == arrays.path
    assert same_key.cache_hit  # threads only change speed
    assert not other.cache_hit and other.path != arrays.path
    assert other.flow.shape == (n, 1, 84, 84)
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]  # no temp folders left


def test_changed_input_misses_and_interrupted_build_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = write_fixture(tmp_path / "r")
    cache = tmp_path / "cache"

    def boom(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(cache_mod, "farneback_flow", boom)
    with AtariHeadDataset(root, "breakout") as ds, pytest.raises(KeyboardInterrupt):
        load_or_build_cache(ds, cache, AtariPreprocessSettings(threads=1))
    assert list(cache.iterdir()) == []
    monkeypatch.undo()

    with AtariHeadDataset(root, "breakout") as ds:
        built = load_or_build_cache(ds, cache, AtariPreprocessSettings(threads=1))
    assert not built.cache_hit and len(built) == 3 + 2 + 4
    label = root / "breakout" / f"{STEM_101}.txt"
    stat = label.stat()
    os.utime(label, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    with AtariHeadDataset(root, "breakout") as ds:
        rebuilt = load_or_build_cache(ds, cache, AtariPreprocessSettings(threads=1))
    assert not rebuilt.cache_hit and rebuilt.path != built.path


def test_cache_under_skip_keeps_only_rows_with_frames(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "r", drop="KM_7654321_3")
    with AtariHeadDataset(root, "breakout", on_error="skip") as ds:
        arrays = load_or_build_cache(ds, tmp_path / "cache", AtariPreprocessSettings(threads=1))
    assert arrays.meta["skipped"] == 1 and len(arrays) == 3 + 2 + 3
    assert list(arrays.frame_id[-3:]) == ["KM_7654321_1", "KM_7654321_2", "KM_7654321_4"]
    assert list(arrays.action[-3:]) == [0, 11, -1] and list(arrays.valid[-3:]) == [1, 1, 0]
    grey = [int(np.asarray(f).mean().round()) for f in arrays.frames[-3:]]
    assert grey == [10, 20, 40]
    # The row after the gap gets flow from the frame before the gap.
    want = farneback_flow(arrays.frames[-2], arrays.frames[-1]).transpose(2, 0, 1)
    assert np.allclose(arrays.flow[-1], want, atol=0.02)


def test_two_games_share_one_root(tmp_path: Path) -> None:
    write_atari_head_synth(tmp_path, game="Breakout", trials=1, frames=5, seed=1)
    write_atari_head_synth(tmp_path, game="MsPacman", trials=1, frames=5, seed=1)
    games = [ln.split(",")[0] for ln in (tmp_path / "meta_data.csv").read_text().splitlines()[1:]]
    assert games == ["breakout", "ms_pacman"]
    for game in ("breakout", "ms_pacman"):
        with AtariHeadDataset(tmp_path, game) as ds:
            assert len(ds.trials) == 1 and ds.trials[0].game == game


# -- partial downloads -------------------------------------------------------------------


def _list_more_trials(root: Path, rows: list[str]) -> None:
    meta = root / "meta_data.csv"
    meta.write_text(meta.read_text() + "\n".join(rows) + "\n")


def test_partial_download_loads_the_present_trials_and_warns_once(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    root = write_fixture(tmp_path / "r")
    # Two more breakout trials listed, neither downloaded (one continues a present trial).
    _list_more_trials(
        root,
        [
            "breakout,250, KM,0,40,5,200000,3,0.7,0.4,0,False,20",
            "breakout,251, KM,205,41,5,200000,3,0.7,0.4,0,False,20",
        ],
    )
    with caplog.at_level(logging.WARNING), AtariHeadDataset(root, "breakout") as ds:
        assert [t.trial_id for t in ds.trials] == [100, 101, 205]
        assert ds.absent_trials == 2
        assert len(ds.read_trial(ds.trials[2]).labels) == 4  # present trials read as before
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1, warnings
    assert "2 trial(s)" in warnings[0] and "partial download" in warnings[0]
    assert "loading the 3 present" in warnings[0]


def test_partial_download_with_no_trial_of_the_game_present_is_an_error(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "r")
    _list_more_trials(root, ["space_invaders,400, KM,0,40,5,200000,3,0.7,0.4,0,False,20"])
    (root / "space_invaders").mkdir()
    with pytest.raises(DatasetError, match="no trial of game 'space_invaders' has files.*1 listed"):
        AtariHeadDataset(root, "space_invaders")


def test_a_present_trial_missing_one_file_still_follows_on_error(tmp_path: Path) -> None:
    root = write_fixture(tmp_path / "r")
    _list_more_trials(root, ["breakout,250, KM,0,40,5,200000,3,0.7,0.4,0,False,20"])
    (root / "breakout" / f"{STEM_205}.txt").unlink()  # its archive is still there
    with pytest.raises(DatasetError, match="trial 205 has no label file"):
        AtariHeadDataset(root, "breakout")
    with AtariHeadDataset(root, "breakout", on_error="skip") as ds:
        assert [t.trial_id for t in ds.trials] == [100, 101] and ds.absent_trials == 1
        assert ds.skipped == 1


def test_game_names_in_any_spelling_map_to_ale_names() -> None:
    from gazebench.gaze.data.atari_head import ale_game_name

    for spelling in ("breakout", "Breakout", "BREAKOUT"):
        assert ale_game_name(spelling) == "Breakout"
    for spelling in ("ms_pacman", "MsPacman", "mspacman"):
        assert ale_game_name(spelling) == "MsPacman"
    with pytest.raises(ValueError, match="unknown Atari game 'breakoutt'"):
        ale_game_name("breakoutt")
