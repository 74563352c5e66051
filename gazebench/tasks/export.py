"""`gazebench export onnx checkpoint=<run dir>`: a trained model as an ONNX file.

- A train-ppo run (or a checkpoint file) gives `policy.onnx`: its backbone, fusion (and frozen
  extractor) and heads, from `pixels` (uint8, B x H x W x 3) and, where the fusion reads gaze,
  `gaze` (uint8, B x 1 x H x W) to `logits` (B x actions) and `value` (B x 1); a memory policy
  also takes `is_init` (B x 1 bool) and its state (B x 1 x size each) and returns the next
  state (`next_<key>`). The run's config
  rides along in the model's metadata (`gazebench`), so `gazebench eval checkpoint=policy.onnx`
  rebuilds the env and the gaze source around it.
- A policy on box observations (a detector backbone, or `oracle_boxes`) exports from its box
  vector, `features` (float32, B x top_k * (5 + classes)), as Peek-a-bot's engine feeds its
  policy the detector's output: torchvision's detection post-processing (score threshold,
  class-wise NMS, top-K) and the oracle's connected regions are not traced. The box backbone's
  frozen weights go beside it as `box_features.pt`, from which eval rebuilds the boxes.
- A train-gaze run gives `gaze.onnx`: its image model, `image` (float, B x 3 x H x W in [0, 1])
  to `heatmap` (B x 1 x H x W).

Every export is checked before it is kept: onnxruntime runs it on random inputs beside
PyTorch, and the largest difference is printed and recorded in summary.json.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import torch
import torch.nn as nn
from omegaconf import DictConfig, OmegaConf, open_dict

from gazebench.models.frozen import FEATURES_KEY, with_box_features
from gazebench.runtime.checkpoint import load_checkpoint, save_checkpoint
from gazebench.runtime.errors import CheckpointError, ConfigError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.validate import require_choice, require_number, value_or_none

log = logging.getLogger(__name__)
FORMATS = ("onnx",)
METADATA_KEY = "gazebench"
OPSET = 17
BOX_FEATURES_FILE = "box_features.pt"  # beside a box policy's policy.onnx
BOX_KIND = "box_features"


def validate(cfg: DictConfig) -> None:
    require_choice(cfg, "format", FORMATS)
    require_number(cfg, "tolerance", low=0.0, low_inclusive=False)
    _source(cfg)


def _source(cfg: DictConfig) -> tuple[str, Path]:
    """("gaze", gaze.pt) for a train-gaze run, ("policy", checkpoint) for a PPO one."""
    checkpoint = value_or_none(cfg, "checkpoint")
    if not checkpoint:
        raise ConfigError("checkpoint is required: checkpoint=<train-ppo or train-gaze run dir>")
    p = Path(str(checkpoint)).expanduser()
    if (p.is_dir() and (p / "gaze.pt").is_file()) or (p.is_file() and p.name == "gaze.pt"):
        return "gaze", p / "gaze.pt" if p.is_dir() else p
    from gazebench.tasks.train_ppo import load_policy_checkpoint

    load_policy_checkpoint(str(p))  # a one-line CheckpointError for anything else
    return "policy", p


class PolicyGraph(nn.Module):
    """An ActorCritic as one forward: pixels (+ gaze) -> logits, value. A memory policy takes
    `is_init` (B x 1 bool: an episode's first step, where the state restarts from zeros) and
    its state (`state_keys`, each B x 1 x memory_size) after them, and also returns the next
    state (`next_<key>`), which the caller feeds back at the env's next step."""

    def __init__(self, ac: Any):
        from gazebench.models.backbones import BoxBackbone

        super().__init__()
        self.frozen = ac.frozen
        # box observations: the graph starts at the box vector (see the module docstring)
        self.box_input = ac.frozen is not None and isinstance(ac.frozen.backbone, BoxBackbone)
        self.state_keys = tuple(ac.state_keys)
        self.rnn = None
        if self.state_keys:  # encoder = TensorDictSequential(encoder net, LSTM/GRU module)
            mem = ac.encoder[-1]
            self.rnn = mem.lstm if hasattr(mem, "lstm") else mem.gru
            self.encoder = ac.encoder[0].module
        else:
            self.encoder = ac.encoder.module
        self.actor_net = ac.actor.module[0].module
        self.critic_net = ac.critic.module
        self.uses_gaze = "gaze" in ac.encoder.in_keys
        fusion = getattr(self.encoder, "fusion", None)
        if getattr(fusion, "fused_first_conv", False):
            # weighted fusion's fused conv1 builds its kernel per batch, which ONNX cannot
            # express; the direct form (weights * rgb, then conv1) is the same function
            fusion.fused_first_conv = False

    @property
    def input_names(self) -> list[str]:
        first = FEATURES_KEY if self.box_input else "pixels"
        return [first, *(["gaze"] if self.uses_gaze else []), *self._memory_inputs()]

    @property
    def output_names(self) -> list[str]:
        return ["logits", "value", *(f"next_{k}" for k in self.state_keys)]

    def _memory_inputs(self) -> list[str]:
        return ["is_init", *self.state_keys] if self.state_keys else []

    def forward(self, pixels: torch.Tensor, *rest: torch.Tensor):
        gaze = rest[0] if self.uses_gaze else None
        if self.box_input:  # `pixels` is the box vector here
            hidden = pixels
        elif self.frozen is not None:
            x = pixels.permute(0, 3, 1, 2).to(torch.float32) / 255.0
            hidden = self.frozen.backbone(x)
        else:
            hidden = self.encoder(pixels, gaze) if self.uses_gaze else self.encoder(pixels)
        if self.rnn is None:
            return self.actor_net(hidden), self.critic_net(hidden)
        is_init, *states = rest[1:] if self.uses_gaze else rest
        fresh = is_init.reshape(-1, 1, 1)
        # (B, layers, H) -> (layers, B, H), zeros at an episode's first step (as in training)
        h0 = [torch.where(fresh, torch.zeros_like(s), s).transpose(0, 1) for s in states]
        out, nxt = self.rnn(hidden.unsqueeze(1), tuple(h0) if len(h0) == 2 else h0[0])
        hidden = out.squeeze(1)
        nxt = nxt if isinstance(nxt, tuple) else (nxt,)
        return self.actor_net(hidden), self.critic_net(hidden), *(s.transpose(0, 1) for s in nxt)


def _export(module: nn.Module, args: tuple, path: Path, inputs: list[str], outputs: list[str]):
    # TorchScript-based export: it needs no package beyond torch (the torch.export-based one
    # needs onnxscript), and these graphs (convs, linears, attention) are static.
    import warnings

    module.eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            args,
            str(path),
            input_names=inputs,
            output_names=outputs,
            dynamic_axes={n: {0: "batch"} for n in inputs + outputs},
            opset_version=OPSET,
            dynamo=False,
        )


def _add_metadata(path: Path, payload: dict[str, Any]) -> None:
    try:
        import onnx
    except ImportError as e:
        raise ConfigError(
            "export onnx needs the onnx package: pip install 'gazebench[onnx]'"
        ) from e
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(payload)
    onnx.save(model, str(path))


def _max_diff(path: Path, feeds: dict[str, torch.Tensor], expected: list[torch.Tensor]) -> float:
    from gazebench.models.backbones.onnx import open_session

    session = open_session(path, field="export")
    got = session.run(None, {k: v.numpy() for k, v in feeds.items()})
    return max(
        float((torch.from_numpy(g) - e).abs().max()) for g, e in zip(got, expected, strict=True)
    )


def _export_policy(checkpoint: Path, out: Path, seed: int) -> tuple[Path, float]:
    from gazebench.models.backbones import frame_hw
    from gazebench.models.backbones.onnx import OnnxBackbone
    from gazebench.models.factory import frame_resolution, make_actor_critic
    from gazebench.tasks.train_ppo import load_policy_checkpoint

    state = load_policy_checkpoint(str(checkpoint))
    config = OmegaConf.create(state["config"])
    ac = make_actor_critic(config, int(state["n_actions"]))
    ac.modules().load_state_dict(state["model"])
    ac.rollout_mode()
    if ac.frozen is not None and isinstance(ac.frozen.backbone, OnnxBackbone):
        raise ConfigError(
            f"checkpoint={checkpoint}: its backbone is already an ONNX file "
            f"({ac.frozen.backbone.path}); export runs on PyTorch modules"
        )
    graph = PolicyGraph(ac).eval()
    h, w = frame_hw(frame_resolution(config))
    g = torch.Generator().manual_seed(seed)
    if graph.box_input:  # box vectors: coordinates, scores and one-hots are all in [0, 1]
        feeds = {FEATURES_KEY: torch.rand(3, ac.frozen.out_dim, generator=g)}
    else:
        feeds = {"pixels": torch.randint(0, 256, (3, h, w, 3), dtype=torch.uint8, generator=g)}
    if graph.uses_gaze:
        feeds["gaze"] = torch.randint(0, 256, (3, 1, h, w), dtype=torch.uint8, generator=g)
    memory_size = 0
    if graph.state_keys:  # a mix of fresh and carried states, so both paths are checked
        memory_size = int(graph.rnn.hidden_size)
        feeds["is_init"] = torch.tensor([[True], [False], [False]])
        for key in graph.state_keys:
            feeds[key] = torch.randn(3, 1, memory_size, generator=g)
    assert list(feeds) == graph.input_names
    path = out / "policy.onnx"
    _export(graph, tuple(feeds.values()), path, list(feeds), graph.output_names)
    features_file = None
    if graph.box_input:  # the box backbone's frozen weights (a detector's; none for the oracle)
        features_file = BOX_FEATURES_FILE
        save_checkpoint(out / features_file, {"kind": BOX_KIND, "model": ac.frozen.state_dict()})
    _add_metadata(
        path,
        {
            "kind": "ppo_policy",
            "features_file": features_file,
            "config": state["config"],
            "n_actions": int(state["n_actions"]),
            "inputs": list(feeds),
            "state_keys": list(graph.state_keys),
            "memory_size": memory_size,
            "source": str(checkpoint),
        },
    )
    with torch.no_grad():
        expected = list(graph(*feeds.values()))
    return path, _max_diff(path, feeds, expected)


def _export_gaze(gaze_pt: Path, out: Path, seed: int) -> tuple[Path, float]:
    from gazebench.gaze.models import IMAGE_KIND, from_checkpoint

    try:
        model = from_checkpoint(gaze_pt, kind=IMAGE_KIND).eval()
    except CheckpointError as e:
        raise CheckpointError(
            f"checkpoint={gaze_pt}: {e} (export onnx takes image gaze models)"
        ) from e
    res = int(model.init_kwargs["resolution"])
    image = torch.rand(3, 3, res, res, generator=torch.Generator().manual_seed(seed))
    path = out / "gaze.onnx"
    _export(model, (image,), path, ["image"], ["heatmap"])
    _add_metadata(
        path,
        {"kind": "image_gaze_model", "model": model.model_name, "source": str(gaze_pt)},
    )
    with torch.no_grad():
        expected = [model(image)]
    return path, _max_diff(path, {"image": image}, expected)


def run(cfg: DictConfig) -> dict[str, Any]:
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    kind, source = _source(cfg)
    export = _export_gaze if kind == "gaze" else _export_policy
    path, diff = export(source, run_dir, int(cfg.seed))
    if diff > float(cfg.tolerance):
        path.unlink()
        raise ConfigError(
            f"checkpoint={source}: onnxruntime's outputs differ from PyTorch's by {diff:.2e} "
            f"(tolerance {cfg.tolerance:g}); the export was not kept"
        )
    print(f"exported {kind} to {path} (onnxruntime vs PyTorch: max |diff| {diff:.2e})")
    metrics = {"export/max_abs_diff": diff}
    write_summary(cfg, metrics, exported=str(path), source=str(source), kind=kind)
    return metrics


def is_onnx(path: Any) -> bool:
    return str(path).endswith(".onnx")


def onnx_policy_state(path: str | Path, field: str = "checkpoint") -> dict[str, Any]:
    """What eval needs of an exported policy: its run's config, its action count, and the
    onnxruntime session (`session`), from the file's `gazebench` metadata."""
    from gazebench.models.backbones.onnx import open_session

    session = open_session(path, field=field)
    meta = session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
    try:
        payload = json.loads(meta) if meta else None
    except json.JSONDecodeError:
        payload = None
    if not payload or payload.get("kind") != "ppo_policy":
        raise CheckpointError(
            f"{field}={path}: not a policy exported by `gazebench export onnx` (no gazebench "
            "metadata with kind ppo_policy)"
        )
    state = {**payload, "session": session, "onnx": str(path)}
    if payload.get("features_file"):
        state["frozen"] = _box_features(path, payload, field)
    return state


def _box_features(path: str | Path, payload: dict[str, Any], field: str) -> nn.Module:
    """The frozen box backbone of an exported box policy, from the run's config and the
    weights saved beside the export."""
    from gazebench.models.factory import make_frozen_features

    weights = Path(path).with_name(str(payload["features_file"]))
    if not weights.is_file():
        raise CheckpointError(
            f"{field}={path}: a box policy needs {weights.name} beside it (written by "
            "`gazebench export onnx`); it is missing"
        )
    config = OmegaConf.create(payload["config"])
    with open_dict(config):  # its weights come from the file; no download, no cache lookup
        config.backbone.weights = None
    frozen = make_frozen_features(config)
    try:
        frozen.load_state_dict(load_checkpoint(weights, field=field, kind=BOX_KIND)["model"])
    except RuntimeError as e:
        raise CheckpointError(f"{field}={weights}: not this policy's box backbone ({e})") from e
    return frozen


def onnx_policy_fn(state: dict[str, Any], greedy: bool):
    """An eval policy over an exported policy: logits from onnxruntime, then the same
    Categorical sample (or argmax) that the PyTorch actor takes. A memory policy's state is
    carried per env between its steps, as the PyTorch path does."""
    from gazebench.algos.evaluation import RecurrentState

    session, inputs = state["session"], list(state["inputs"])
    frozen = state.get("frozen")  # a box policy: its boxes are computed here, as in PyTorch
    keys = tuple(state.get("state_keys") or ())
    memory = RecurrentState(keys, int(state.get("memory_size") or 0)) if keys else None
    outputs = ["logits", *(f"next_{k}" for k in keys)]

    def policy(obs, infos: Any, idx: list[int]) -> torch.Tensor:
        if frozen is not None:
            obs = with_box_features(frozen, obs)
        if memory is not None:
            obs = memory.into(obs, idx)
        feeds = {name: obs[name].numpy() for name in inputs}
        out = session.run(outputs, feeds)
        if memory is not None:
            memory.keep({k: torch.from_numpy(v) for k, v in zip(keys, out[1:], strict=True)}, idx)
        logits = torch.from_numpy(out[0])
        if greedy:
            return logits.argmax(-1)
        return torch.distributions.Categorical(logits=logits, validate_args=False).sample()

    return policy
