"""Fuzzing the loaders of outside data (issue 11 §3, R2): whatever a file holds, the Atari-HEAD
label parser and the SALICON loaders either load it or raise the project's one-line
DatasetError (which the CLI turns into exit 2). Never another exception."""

from __future__ import annotations

import json
import string
import tempfile
from pathlib import Path

import numpy as np
import pytest
import scipy.io
from hypothesis import HealthCheck, event, given, reject, settings
from hypothesis import strategies as st

from gazebench.gaze.data import DatasetError
from gazebench.gaze.data.atari_head import LABEL_HEADER, META_HEADER, AtariHeadDataset
from gazebench.gaze.data.salicon import read_salicon_fixations, read_salicon_json

pytestmark = pytest.mark.slow  # hypothesis: hundreds of generated files

FUZZ = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])

META = ",".join(META_HEADER) + "\nbreakout,100,RZ,0,12,3,180000,null,0.6,0.3,0,False,20\n"
STEM = "100_RZ_1234567_Aug-01-10-00-00"

# Fields a label row is made of: well-formed values, nulls, junk and the odd unicode.
_field = st.one_of(
    st.sampled_from(["null", "", "0", "-1", "3", "17", "1e309", "nan", "inf", "-0", "1.5"]),
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.text(alphabet=string.printable.replace(",", "").replace("\n", ""), max_size=8),
    st.text(max_size=4).filter(lambda s: "," not in s and "\n" not in s and "\r" not in s),
)
_row = st.one_of(
    st.lists(_field, min_size=0, max_size=14).map(",".join),
    st.builds(  # a mostly valid row with a random tail of gaze values
        lambda fid, a, tail: ",".join([fid, "1", "0", "50", "0", str(a), *tail]),
        st.text(alphabet=string.ascii_letters + string.digits + "_", min_size=1, max_size=10),
        st.integers(-3, 20),
        st.lists(_field, max_size=6),
    ),
)
_header = st.one_of(st.just(",".join(LABEL_HEADER)), st.lists(_field, max_size=8).map(",".join))


def _atari_root(dir: Path, label_bytes: bytes) -> Path:
    dir.mkdir(parents=True, exist_ok=True)
    (dir / "meta_data.csv").write_text(META)
    (dir / "breakout").mkdir()
    (dir / "breakout" / f"{STEM}.txt").write_bytes(label_bytes)
    (dir / "breakout" / f"{STEM}.tar.bz2").write_bytes(b"")  # present; labels only are read
    return dir


def _read_labels(label_bytes: bytes, on_error: str) -> int | None:
    """The rows read, or None for a clean DatasetError."""
    with tempfile.TemporaryDirectory() as d:
        root = _atari_root(Path(d), label_bytes)
        try:
            with AtariHeadDataset(root, "breakout", on_error=on_error) as ds:
                labels = ds.read_labels(ds.trials[0])
                assert len(labels.frame_ids) == len(labels.action)
                return len(labels.frame_ids)
        except DatasetError as e:
            assert "\n" not in str(e)
            return None


def test_the_fuzzing_fixture_reads_a_valid_file():
    text = (
        ",".join(LABEL_HEADER)
        + "\nRZ_1_2,1,0,50,0,3,10.5,20.5,11,21\nnull,null,null,null,null,null,null\n"
    )
    assert _read_labels(text.encode(), "raise") == 1


@FUZZ
@given(
    header=_header, rows=st.lists(_row, max_size=12), on_error=st.sampled_from(["raise", "skip"])
)
def test_atari_head_label_rows_load_or_raise_a_dataset_error(header, rows, on_error):
    n = _read_labels(("\n".join([header, *rows]) + "\n").encode("utf-8", "surrogatepass"), on_error)
    event("loaded" if n is not None else "DatasetError")


@FUZZ
@given(data=st.binary(max_size=400), on_error=st.sampled_from(["raise", "skip"]))
def test_atari_head_label_bytes_load_or_raise_a_dataset_error(data, on_error):
    _read_labels(data, on_error)


_json_value = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-5, 5),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=6),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=20,
)
_image = st.fixed_dictionaries(
    {
        "id": st.one_of(st.integers(0, 3), _json_value),
        "file_name": st.one_of(st.text(max_size=6), _json_value),
    },
    optional={"width": _json_value, "height": _json_value},
)
_annotation = st.fixed_dictionaries(
    {
        "image_id": st.one_of(st.integers(0, 3), _json_value),
        "fixations": st.one_of(
            st.lists(
                st.lists(st.one_of(st.integers(-2, 700), _json_value), max_size=3), max_size=4
            ),
            _json_value,
        ),
    }
)
_salicon_json = st.one_of(
    _json_value,
    st.fixed_dictionaries(
        {
            "images": st.one_of(st.lists(_image, max_size=4), _json_value),
            "annotations": st.one_of(st.lists(_annotation, max_size=5), _json_value),
        }
    ),
)


def _loads_or_dataset_error(fn, path: Path) -> None:
    try:
        fn(path)
    except DatasetError as e:
        assert "\n" not in str(e)


@FUZZ
@given(doc=_salicon_json)
def test_salicon_json_loads_or_raises_a_dataset_error(doc):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "fixations_train2015.json"
        path.write_text(json.dumps(doc, allow_nan=True))
        _loads_or_dataset_error(read_salicon_json, path)


_mat_leaf = st.one_of(
    st.integers(-3, 700),
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.text(alphabet=string.ascii_letters, max_size=5),
    st.lists(st.floats(-5, 700), min_size=0, max_size=7).map(np.array),
    st.lists(st.integers(0, 700), min_size=1, max_size=8).map(lambda v: np.array(v).reshape(-1, 1)),
)
_mat = st.dictionaries(
    st.sampled_from(["gaze", "resolution", "image", "other"]),
    st.one_of(
        _mat_leaf,
        st.lists(
            st.dictionaries(st.sampled_from(["fixations", "location", "x"]), _mat_leaf, max_size=2),
            max_size=3,
        ),
    ),
    max_size=3,
)


@FUZZ
@given(content=_mat)
def test_salicon_mat_loads_or_raises_a_dataset_error(content):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "COCO_train2014_000000000009.mat"
        try:
            scipy.io.savemat(path, content)
        except Exception:  # what scipy cannot write is no file to fuzz with
            reject()
        _loads_or_dataset_error(read_salicon_fixations, path)


@pytest.mark.parametrize(
    "loader,name", [(read_salicon_json, "fixations.json"), (read_salicon_fixations, "x.mat")]
)
@FUZZ
@given(data=st.binary(max_size=300))
def test_salicon_bytes_load_or_raise_a_dataset_error(loader, name, data):
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / name
        path.write_bytes(data)
        _loads_or_dataset_error(loader, path)


def test_bytes_that_are_not_utf8_name_the_file_and_line(tmp_path):
    """The fuzzer's first find: a label file with a stray 0x80 byte crashed with
    UnicodeDecodeError instead of a DatasetError."""
    good = ",".join(LABEL_HEADER) + "\nRZ_1_2,1,0,50,0,3,10.5,20.5\n"
    root = _atari_root(tmp_path / "a", good.encode() + b"\x80\xffbad\n")
    with AtariHeadDataset(root, "breakout") as ds:
        try:
            ds.read_labels(ds.trials[0])
        except DatasetError as e:
            assert f"{STEM}.txt: not UTF-8 text at or after line" in str(e)
        else:
            raise AssertionError("a non-UTF-8 label file loaded")
    root = _atari_root(tmp_path / "b", good.encode())
    (root / "meta_data.csv").write_bytes(META.encode() + b"breakout,\xe9\xff,RZ\n")
    try:
        AtariHeadDataset(root, "breakout")
    except DatasetError as e:
        assert "meta_data.csv: not UTF-8 text at or after line" in str(e)
    else:
        raise AssertionError("a non-UTF-8 meta_data.csv loaded")
