"""ONNX in and out (issue 9 §2): `backbone=onnx` runs an ONNX encoder through onnxruntime,
`gazebench export onnx` writes a policy or a gaze model that onnxruntime runs as PyTorch does,
and `gazebench eval checkpoint=<policy.onnx>` plays the exported policy."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import pytest
import torch
import torch.nn as nn
from omegaconf import OmegaConf
from tensordict import TensorDict

from gazebench.gaze.models import FastHeatmap, to_checkpoint
from gazebench.models.backbones.onnx import OnnxBackbone, open_session
from gazebench.models.factory import make_frozen_features
from gazebench.runtime.errors import ConfigError
from gazebench.tasks import evaluate, export, train_ppo

ort = pytest.importorskip("onnxruntime")


class Encoder(nn.Module):
    def __init__(self, in_channels: int = 3):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(in_channels, 8, 4, stride=4), nn.ReLU(), nn.Flatten(), nn.LazyLinear(16)
        )

    def forward(self, x):
        return self.net(x)


def write_onnx(path: Path, module: nn.Module, example: torch.Tensor, dynamic: bool = True) -> Path:
    module.eval()
    with torch.no_grad():
        module(example)  # materialise lazy layers
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (example,),
            str(path),
            input_names=["x"],
            output_names=["y"],
            dynamic_axes={"x": {0: "b"}, "y": {0: "b"}} if dynamic else None,
            dynamo=False,
        )
    return path


def test_an_onnx_encoder_gives_the_torch_modules_features(tmp_path):
    torch.manual_seed(0)
    enc = Encoder()
    path = write_onnx(tmp_path / "enc.onnx", enc, torch.rand(1, 3, 32, 32))
    backbone = OnnxBackbone(str(path), resolution=32)
    assert backbone.out_dim == 16 and len(backbone.digest) == 64
    x = torch.rand(5, 3, 32, 32)
    with torch.no_grad():
        torch.testing.assert_close(backbone(x), enc(x), atol=1e-5, rtol=1e-5)


def test_train_ppo_on_an_onnx_encoder_and_eval(tiny_cfg, tmp_path):
    path = write_onnx(tmp_path / "enc.onnx", Encoder(), torch.rand(1, 3, 32, 32))
    cfg = tiny_cfg(["backbone=onnx", f"backbone.path={path}"])
    train_ppo.validate(cfg)
    assert make_frozen_features(cfg).out_dim == 16
    train_ppo.run(cfg)
    ev = tiny_cfg(
        [f"checkpoint={cfg.paths.output_dir}", "episodes=2"], sub="ev", config_name="eval"
    )
    assert evaluate.run(ev)["eval/episodes"] == 2


@pytest.mark.parametrize(
    "make,match",
    [
        (lambda d: write_onnx(d / "flat.onnx", nn.Linear(12, 4), torch.rand(1, 12)), "rank 2"),
        (
            lambda d: write_onnx(
                d / "rgba.onnx", Encoder(4), torch.rand(1, 4, 32, 32), dynamic=False
            ),
            "4 channels",
        ),
        (lambda d: d / "missing.onnx", "no such ONNX file"),
        (
            lambda d: (d / "junk.onnx").write_bytes(b"not onnx") and d / "junk.onnx",
            "not a readable",
        ),
    ],
    ids=["rank", "channels", "missing", "junk"],
)
def test_a_bad_onnx_encoder_is_refused_at_config_time(tiny_cfg, tmp_path, make, match):
    path = make(tmp_path)
    cfg = tiny_cfg(["backbone=onnx", f"backbone.path={path}"])
    with pytest.raises(ConfigError, match=match):
        train_ppo.validate(cfg)


def test_an_onnx_encoder_cannot_be_fine_tuned(tiny_cfg, tmp_path):
    path = write_onnx(tmp_path / "enc.onnx", Encoder(), torch.rand(1, 3, 32, 32))
    cfg = tiny_cfg(["backbone=onnx", f"backbone.path={path}", "backbone.frozen=false"])
    with pytest.raises(ConfigError, match="set backbone.frozen=true"):
        train_ppo.validate(cfg)


def _policy_run(tiny_cfg, tmp_path, overrides: list[str]) -> Path:
    cfg = tiny_cfg(overrides, sub="train")
    train_ppo.validate(cfg)
    train_ppo.run(cfg)
    return Path(cfg.paths.output_dir)


def _export(tiny_cfg, checkpoint: Path, sub: str) -> tuple[Path, dict]:
    cfg = tiny_cfg([f"checkpoint={checkpoint}"], sub=sub, config_name="export")
    export.validate(cfg)
    metrics = export.run(cfg)
    summary = json.loads((Path(cfg.paths.output_dir) / "summary.json").read_text())
    return Path(summary["exported"]), metrics


@pytest.mark.parametrize(
    "overrides",
    [
        ["fusion=weighted", "gaze=saliency"],  # feed-forward, with a gaze input
        ["backbone=resnet18", "backbone.frozen=true"],  # the frozen extractor goes in the graph
        ["policy.memory=lstm", "policy.memory_size=16"],  # state in, state out
        ["policy.memory=gru", "policy.memory_size=16", "backbone=resnet18", "backbone.frozen=true"],
    ],
    ids=["weighted", "frozen_resnet18", "lstm", "frozen_gru"],
)
def test_an_exported_policy_runs_in_onnxruntime_as_in_pytorch(tiny_cfg, tmp_path, overrides):
    run = _policy_run(tiny_cfg, tmp_path, overrides)
    path, metrics = _export(tiny_cfg, run, "export")
    assert path.name == "policy.onnx" and metrics["export/max_abs_diff"] <= 1e-4
    state = export.onnx_policy_state(path)
    ckpt = train_ppo.load_policy_checkpoint(str(run))
    assert state["n_actions"] == ckpt["n_actions"] and state["config"] == ckpt["config"]
    # new inputs, checked here independently of the command's own check
    from gazebench.models.factory import make_actor_critic

    ac = make_actor_critic(OmegaConf.create(ckpt["config"]), ckpt["n_actions"])
    ac.modules().load_state_dict(ckpt["model"])
    ac.rollout_mode()
    graph = export.PolicyGraph(ac)
    g = torch.Generator().manual_seed(7)
    feeds = {"pixels": torch.randint(0, 256, (6, 32, 32, 3), dtype=torch.uint8, generator=g)}
    if "gaze" in state["inputs"]:
        feeds["gaze"] = torch.randint(0, 256, (6, 1, 32, 32), dtype=torch.uint8, generator=g)
    keys = tuple(state["state_keys"])
    assert keys == tuple(ac.state_keys)
    if keys:  # episodes' first steps (state restarts at zero) beside carried states
        feeds["is_init"] = torch.tensor([[True], [False], [True], [False], [False], [True]])
        for key in keys:
            feeds[key] = torch.randn(6, 1, 16, generator=g)
    assert list(feeds) == state["inputs"]
    got = open_session(path).run(None, {k: v.numpy() for k, v in feeds.items()})
    assert len(got) == 2 + len(keys)
    with torch.no_grad():
        ref = graph(*feeds.values())
    for a, b in zip(got, ref, strict=True):
        torch.testing.assert_close(torch.from_numpy(a), b, atol=1e-4, rtol=0)
    # and against the policy as training and eval run it (TorchRL's modules, not the graph)
    greedy, nxt = ac.act_with_state(TensorDict(feeds, [6]), greedy=True)
    assert torch.equal(torch.from_numpy(got[0]).argmax(-1), greedy)
    for k, key in enumerate(keys):
        torch.testing.assert_close(torch.from_numpy(got[2 + k]), nxt[key], atol=1e-4, rtol=0)


@pytest.mark.parametrize(
    "overrides",
    [["fusion=weighted", "gaze=saliency"], ["policy.memory=lstm", "policy.memory_size=16"]],
    ids=["weighted", "lstm"],
)
def test_eval_of_the_export_plays_as_the_checkpoint(tiny_cfg, tmp_path, overrides):
    run = _policy_run(tiny_cfg, tmp_path, overrides)
    path, _ = _export(tiny_cfg, run, "export")
    results = {}
    for name, ckpt in (("pytorch", run), ("onnx", path)):
        ev = tiny_cfg(
            [f"checkpoint={ckpt}", "episodes=3", "policy_mode=greedy"], sub=f"ev_{name}",
            config_name="eval",
        )  # fmt: skip
        evaluate.validate(ev)
        results[name] = evaluate.run(ev)
    for key in ("eval/success_rate", "eval/episode_length", "eval/collisions_per_episode"):
        assert results["onnx"][key] == results["pytorch"][key], key


@pytest.mark.parametrize(
    "kwargs", [{}, {"decoder_stride": 2, "prior": "gated"}], ids=["stride4", "stride2-gated"]
)
def test_a_gaze_model_exports_and_a_non_policy_onnx_is_refused_by_eval(tiny_cfg, tmp_path, kwargs):
    gaze_run = tmp_path / "gaze_run"
    gaze_run.mkdir()
    torch.manual_seed(0)
    model = FastHeatmap(resolution=32, **kwargs)
    if model.prior is not None:  # off its flat, zero-gated start, so the export is tested
        with torch.no_grad():
            model.prior.logits.normal_()
            model.prior.gate.weight.normal_()
    torch.save(to_checkpoint(model), gaze_run / "gaze.pt")
    path, metrics = _export(tiny_cfg, gaze_run, "export_gaze")
    assert path.name == "gaze.onnx" and metrics["export/max_abs_diff"] <= 1e-4
    image = torch.rand(4, 3, 32, 32)
    (heat,) = open_session(path).run(None, {"image": image.numpy()})
    with torch.no_grad():
        torch.testing.assert_close(torch.from_numpy(heat), model.eval()(image), atol=1e-4, rtol=0)
    with pytest.raises(Exception, match="not a policy exported by"):
        export.onnx_policy_state(path)
