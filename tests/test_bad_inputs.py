"""R2 (issue 11 §3): bad inputs across the commands, as files and values, each a row. Every one
exits 2 with one line naming the field or file, leaves no run dir, prints no traceback, and
loses nothing already written (a finished run beside it is untouched).

`tests/test_cli.py::test_bad_input_exits_2_with_one_line_and_no_run_dir` holds the config-value
rows; this table holds the rest, mostly files: checkpoints, datasets, archives and weights,
which the fixture below writes.
"""

from __future__ import annotations

import io
import json
import tarfile
from pathlib import Path

import pytest
import torch
from test_cli import run_dirs

from gazebench import cli


@pytest.fixture
def bad(tmp_path):
    """Bad files of every kind a command reads, by name."""
    d = tmp_path / "bad"
    d.mkdir()
    (d / "torn.pt").write_bytes(b"PK\x03\x04 half a checkpoint")
    (d / "noise.pt").write_bytes(bytes(range(256)) * 8)  # no archive at all
    torch.save({"weights": 1}, d / "foreign.pt")
    torch.save({"kind": "image", "model": {}}, d / "gaze_kind.pt")  # a gaze.pt, not a policy
    torch.save({"kind": "ppo", "x": Path("/")}, d / "pickled.pt")  # an object, not data
    (d / "empty_dir").mkdir()
    (d / "not_json.json").write_text("{ not json")
    (d / "no_lists.json").write_text(json.dumps({"images": {}, "annotations": []}))
    (d / "weights.pt").write_bytes(b"not a state dict")
    from gazebench.models.backbones import NatureCNN

    torch.save(NatureCNN(resolution=32).state_dict(), d / "nature_cnn_weights.pt")
    import warnings

    with warnings.catch_warnings():  # an ONNX model of rank-2 input: not an image encoder
        warnings.simplefilter("ignore")
        torch.onnx.export(
            torch.nn.Linear(12, 4), (torch.rand(1, 12),), str(d / "flat.onnx"), dynamo=False
        )
    # an Atari-HEAD root whose meta_data.csv is not the released header
    (d / "atari_bad_meta").mkdir()
    (d / "atari_bad_meta" / "meta_data.csv").write_text("GameName,trial\nbreakout,1\n")
    (d / "atari_bad_meta" / "breakout").mkdir()
    (d / "atari_no_meta").mkdir()
    # a SALICON-layout root with no images
    (d / "salicon_empty" / "images" / "train").mkdir(parents=True)
    (d / "salicon_empty" / "fixations" / "train").mkdir(parents=True)
    # a tar with a path that climbs out of the archive
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:bz2") as tf:
        info = tarfile.TarInfo("../../evil.png")
        info.size = 3
        tf.addfile(info, io.BytesIO(b"abc"))
    (d / "traversal.tar.bz2").write_bytes(buf.getvalue())
    (d / "finished_run").mkdir()
    (d / "finished_run" / "summary.json").write_text('{"frames": 1}')
    # ablate dirs whose stored config is torn yaml, or a list
    for name, text in (("torn_ablate", "garbage: [\n"), ("list_ablate", "- 1\n")):
        (d / name / ".hydra").mkdir(parents=True)
        (d / name / ".hydra" / "config.yaml").write_text(text)
    return d


ROWS = [
    # checkpoints
    (["eval", "checkpoint={bad}/torn.pt"], "not a readable checkpoint"),
    (["eval", "checkpoint={bad}/noise.pt"], "not a readable checkpoint"),
    (["eval", "checkpoint={bad}/foreign.pt"], "not a gazebench checkpoint"),
    (["eval", "checkpoint={bad}/gaze_kind.pt"], "not a PPO policy"),
    (["eval", "checkpoint={bad}/pickled.pt"], "holds pickled objects that gazebench does not load"),
    (["eval", "checkpoint={bad}/empty_dir"], "run dir has no checkpoints/latest.pt"),
    (["eval", "checkpoint={bad}/nope"], "no such file or directory"),
    (["eval", "policy=random", "checkpoint={bad}/torn.pt"], "policy=random"),
    (["train-ppo", "resume={bad}/torn.pt"], "resume="),
    (["train-ppo", "resume={bad}/gaze_kind.pt"], "resume="),
    (
        ["train-ppo", "gaze=learned", "fusion=weighted", "gaze.checkpoint={bad}/torn.pt"],
        "gaze.checkpoint",
    ),
    (
        ["train-ppo", "gaze=learned", "fusion=weighted", "gaze.checkpoint={bad}/nope"],
        "gaze.checkpoint",
    ),
    (["train-tagil", "imitation=agil", "gaze.checkpoint={bad}/foreign.pt"], "foreign.pt"),
    (["train-tagil", "resume={bad}/pickled.pt"], "resume="),
    # datasets
    (["train-gaze", "dataset.root={bad}/nope"], "dataset.root"),
    (["train-gaze", "dataset.root={bad}/salicon_empty"], "salicon_empty"),
    (
        [
            "train-gaze",
            "gaze_model=tgaze",
            "dataset=atari_head",
            "dataset.root={bad}/atari_bad_meta",
        ],
        "meta_data.csv",
    ),
    (
        [
            "train-gaze",
            "gaze_model=tgaze",
            "dataset=atari_head",
            "dataset.root={bad}/atari_no_meta",
        ],
        "meta_data.csv",
    ),
    (["train-tagil", "dataset.root={bad}/atari_bad_meta"], "meta_data.csv"),
    (["train-tagil", "dataset.game=NoSuchGame"], "dataset.game"),
    (["train-tagil", "dataset=salicon"], "use dataset=atari_head"),
    (["train-ppo", "reward.gaze_shaping=sparse"], "reward.gaze_shaping"),
    # weights files
    (["train-ppo", "backbone=resnet18", "backbone.weights={bad}/weights.pt"], "weights.pt"),
    (["train-ppo", "backbone=resnet18", "backbone.weights={bad}/nope.pt"], "nope.pt"),
    (  # a file for another architecture: its first missing and unexpected keys
        ["train-ppo", "backbone=resnet18", "backbone.weights={bad}/nature_cnn_weights.pt"],
        "not a resnet18 state dict (",
    ),
    (
        ["train-ppo", "backbone=dino_vits16", "env.resolution=32", "backbone.weights=imagenet"],
        "has no torchvision",
    ),
    # ablate and report
    # ONNX encoders and exports
    (["train-ppo", "backbone=onnx", "backbone.path={bad}/flat.onnx"], "has rank 2"),
    (["train-ppo", "backbone=onnx", "backbone.path={bad}/torn.pt"], "not a readable ONNX model"),
    (["export", "onnx", "checkpoint={bad}/empty_dir"], "empty_dir"),
    (["eval", "checkpoint={bad}/flat.onnx"], "not a policy exported by"),
    (["ablate", "ablate.jobs=0"], "ablate.jobs"),
    (["ablate", "ablate.threads=0"], "ablate.threads"),
    (["ablate", "ablation=nope"], "ablation="),
    (["ablate", "resume={bad}/empty_dir"], "resume="),
    (["report", "{bad}/empty_dir"], "holds no finished run"),
    (["report", "{bad}/nope"], "nope"),
    (["report", "{bad}/torn.pt"], "torn.pt: a file, not a directory"),
    (["ablate", "resume={bad}/torn.pt"], "torn.pt: a file, not a directory"),
    (["report", "{bad}/finished_run", "columns=abc"], "columns='abc': must be a list"),
    (["ablate", "resume={bad}/torn_ablate"], "config.yaml is not a readable config"),
    (["ablate", "resume={bad}/list_ablate"], "is not an ablate run's config (a list)"),
    (["ablate", "ablation=fov", "ablate.ci=2"], "ablate.ci=2: must be in (0, 1)"),
    (
        ["ablate", "ablation=fov", "env.fov_deg=abc"],
        "env.fov_deg is a factor of this preset's grid",
    ),
    (
        ["ablate", "ablation=tagil", "gaze_model=agil"],
        "'ablation.studies.gaze.grid={gaze_model: [...]}'",
    ),
    # keys every command shares, and typos in keys
    (["train-ppo", "seed=-1"], "seed=-1: must be an integer in [0, 2**32)"),
    (["train-tagil", "seed=abc"], "seed='abc'"),
    (["train-gaze", "seed=-1"], "seed=-1"),  # not the observer's numpy error
    (["sweep", "seed=0,-1"], "seed=-1"),  # refused before job 0 runs
    (["train-ppo", "train.threads=0"], "train.threads=0: must be null (all cores)"),
    (["eval", "policy=random", "threads=-1"], "threads=-1"),
    (["train-ppo", "trian.seed=1"], "trian.seed: no such key in the train-ppo config"),
    (["train-ppo", "+trian.seed=1"], "+trian.seed: no such section in the train-ppo config"),
    (["train-ppo", "env.resolutoin=84"], "did you mean env.resolution?"),
    (["train-ppo", "env.resolution=3"], "backbone=nature_cnn needs frames of at least 20 px"),
    (["sweep", "env.fov_deg=30,,60"], "'env.fov_deg=30,,60': not an override a sweep can read"),
    (["sweep", "seed=range(0,"], "'seed=range(0,': not an override a sweep can read"),
    (["sweep", "foo", "seed=0,1"], "'foo': not an override a sweep can read"),
    (["train", "ppo", "seed=-1"], "seed=-1"),
    # bench
    (["bench", "suite=data", "bench.data.game=Pong"], "bench.data.game='Pong'"),
    (["bench", "suite=data", "bench.data.frames=-5"], "bench.data.frames=-5"),
    (["bench", "suite=ppo", "bench.sb3_vec_env=foo"], "bench.sb3_vec_env='foo'"),
    (["bench", "suite=gaze", "bench.gaze_checkpoint={bad}/nope"], "bench.gaze_checkpoint="),
    # data
    (["data", "action=kitchen-gaze", "n=-3"], "n"),
    (["data", "action=atari-head-synth", "game=NoSuchGame"], "NoSuchGame"),
]


@pytest.mark.parametrize("argv,needle", ROWS, ids=[" ".join(a)[:60] for a, _ in ROWS])
def test_bad_file_or_value_exits_2_in_one_line_and_keeps_what_was_written(
    argv, needle, bad, capsys, runs_dir
):
    finished = runs_dir / "train-ppo" / "2026-01-01_00-00-00_finished"  # a run from before
    (finished / ".hydra").mkdir(parents=True)
    (finished / "summary.json").write_text('{"frames": 1}')
    argv = [a.replace("{bad}", str(bad)) for a in argv]
    try:  # refused before the run (precheck) returns 2; during it, the run exits 2
        code = cli.main(argv)
    except SystemExit as e:
        code = e.code
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert needle in err, err
    assert "Traceback" not in err
    assert run_dirs(runs_dir) == [finished]
    assert (finished / "summary.json").read_text() == '{"frames": 1}'


def test_the_table_and_test_cli_hold_at_least_30_distinct_bad_inputs():
    import test_cli

    marks = [
        m
        for m in test_cli.test_bad_input_exits_2_with_one_line_and_no_run_dir.pytestmark
        if m.name == "parametrize"
    ]
    assert len(ROWS) + len(marks[0].args[1]) >= 30
