"""Gaze sources for RL (`gaze=learned|observer|saliency|none`), run once per step on the batch.

`GazeTransform` puts the source on top of the batched env in the main process (never in an
env worker): it writes `gaze` (uint8, B x 1 x H x W; 255 = the heatmap's 1.0) next to
`pixels`, and when `reward.gaze_scale > 0` adds scale * IoU(gaze, target mask) to the reward
of every non-success step (the seed's `_augment_reward`; `reward.gaze_shaping: dense`), or,
with `reward.gaze_shaping: potential`, the potential-based form of the same term.
"""

from __future__ import annotations

import abc
import logging
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf, open_dict
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import Transform

from gazebench.gaze.metrics import iou_at
from gazebench.runtime.errors import CheckpointError, ConfigError

log = logging.getLogger(__name__)
SOURCES = ("none", "learned", "observer", "saliency")
GAZE_SHAPINGS = ("dense", "potential")
# Φ(s) = gaze_scale * IoU(gaze, target) of an observation, (..., 1) like the reward: kept with
# each observation under `reward.gaze_shaping=potential`, so that a step's shaping needs no
# state in the transform (rollouts, resets and exact resume carry it).
POTENTIAL_KEY = "gaze_potential"
AUTO = "auto"  # train-ppo's default gaze.source, see resolve_auto_source


class GazeSource(abc.ABC):
    """frames (B, H, W, 3) uint8 [+ extras] -> heatmaps (B, H, W) float32 in [0, 1].

    A source is one subclass and one `conf/gaze/<name>.yaml` whose `_target_` names it:
    `from_config` builds it from that node, and `needs_mask` / `needs_segmentation` say what
    the env must emit for it."""

    needs_mask = False
    needs_segmentation = False

    @classmethod
    def from_config(
        cls,
        gaze_cfg: DictConfig,
        resolution: int,
        seed: int,
        runs_dir: str = "runs",
        device: torch.device | str = "cpu",
    ) -> GazeSource:
        return cls()

    @abc.abstractmethod
    def __call__(
        self, pixels: torch.Tensor, extras: TensorDictBase | None = None
    ) -> torch.Tensor: ...


class LearnedGaze(GazeSource):
    """A train-gaze image model (e.g. FastHeatmap), frozen, batched over envs."""

    def __init__(
        self,
        checkpoint: str | Path,
        resolution: int,
        field: str = "gaze.checkpoint",
        device: torch.device | str = "cpu",
    ):
        from gazebench.gaze.models import IMAGE_KIND, from_checkpoint

        self.path = resolve_gaze_checkpoint(checkpoint, field)
        try:
            self.model = from_checkpoint(self.path, kind=IMAGE_KIND)
        except CheckpointError as e:
            raise CheckpointError(f"{field}={self.path}: {_describe(self.path) or e}") from e
        self.device = torch.device(device)
        self.model.eval().requires_grad_(False).to(self.device)
        model_res = int(
            self.model.init_kwargs.get("out_resolution") or self.model.init_kwargs["resolution"]
        )
        if model_res != int(resolution):
            raise ConfigError(
                f"{field}={self.path}: its heatmaps are {model_res}x{model_res} but env.resolution={resolution}"
            )
        log.info("gaze: learned %s from %s", self.model.model_name, self.path)

    @classmethod
    def from_config(cls, gaze_cfg, resolution, seed, runs_dir="runs", device="cpu") -> LearnedGaze:
        path = resolve_gaze_checkpoint(gaze_cfg.get("checkpoint"), runs_dir=runs_dir)
        return cls(path, resolution, device=device)

    @torch.no_grad()
    def __call__(self, pixels: torch.Tensor, extras: TensorDictBase | None = None) -> torch.Tensor:
        # Frames come from the envs on the CPU; the heatmap goes back there with them.
        heat = self.model(pixels.to(self.device, non_blocking=True).permute(0, 3, 1, 2))
        return heat.squeeze(1).float().to(pixels.device)


class SaliencyGaze(GazeSource):
    """Bottom-up Itti-Koch saliency of each frame."""

    def __call__(self, pixels: torch.Tensor, extras: TensorDictBase | None = None) -> torch.Tensor:
        from gazebench.gaze.saliency import itti_koch_saliency_batch

        return torch.from_numpy(
            np.ascontiguousarray(itti_koch_saliency_batch(pixels.numpy()), dtype=np.float32)
        )


class ObserverGaze(GazeSource):
    """The synthetic observer on privileged segmentation: an upper bound, not a model."""

    needs_mask = True
    needs_segmentation = True

    def __init__(self, observer_cfg: DictConfig | dict | None, seed: int):
        from gazebench.gaze.data.observer import make_observer

        self.observer = make_observer(observer_cfg, seed=seed, field="gaze.observer")
        self.rng = np.random.default_rng(seed)

    @classmethod
    def from_config(cls, gaze_cfg, resolution, seed, runs_dir="runs", device="cpu") -> ObserverGaze:
        return cls(gaze_cfg.get("observer"), seed)

    def __call__(self, pixels: torch.Tensor, extras: TensorDictBase | None = None) -> torch.Tensor:
        if extras is None or "segmentation" not in extras.keys():
            raise ConfigError(
                "gaze=observer needs the env's segmentation; it is privileged env output"
            )
        maps = self.observer.heatmaps(
            pixels.numpy(), extras["segmentation"].numpy(), extras["target_mask"].numpy(), self.rng
        )
        return torch.from_numpy(np.asarray(maps, dtype=np.float32)).reshape(pixels.shape[:-1])


def resolve_gaze_checkpoint(
    checkpoint: str | Path | None, field: str = "gaze.checkpoint", runs_dir: str = "runs"
) -> Path:
    """A gaze.pt file, a train-gaze run dir, or `auto`: the newest train-gaze run."""
    if checkpoint in (None, "", "auto"):
        root = Path(runs_dir) / "train-gaze"
        found = sorted(root.glob("*/gaze.pt"), key=lambda p: p.stat().st_mtime)
        if not found:
            raise ConfigError(
                f"{field}=auto: no train-gaze run under {root}; run `gazebench train-gaze` first "
                "or pass gaze.checkpoint=<run dir or gaze.pt>"
            )
        return found[-1]
    p = Path(str(checkpoint)).expanduser()
    if p.is_dir():
        if not (p / "gaze.pt").exists() and (p / "checkpoints").is_dir():
            raise CheckpointError(
                f"{field}={checkpoint}: is a policy run dir, not a train-gaze run (no gaze.pt)"
            )
        p = p / "gaze.pt"
    if not p.is_file():
        raise CheckpointError(
            f"{field}={checkpoint}: no such gaze checkpoint (a gaze.pt or a train-gaze run dir)"
        )
    return p


def _describe(path: Path) -> str | None:
    """Name the kind of a gazebench checkpoint that is not an image gaze model, if it is one."""
    from gazebench.runtime.checkpoint import load_checkpoint

    try:
        state = load_checkpoint(path)
    except CheckpointError:
        return None
    return f"is a {state['kind']!r} checkpoint, not an image gaze model (make one with `gazebench train-gaze`)"


def resolve_auto_source(cfg: DictConfig) -> str:
    """`gaze.source=auto` (train-ppo's default) becomes `learned` when the fusion uses gaze or
    the gaze reward is on, and `none` otherwise; an explicit source is left as it is. So
    `gazebench train ppo fusion=weighted` fuses the newest train-gaze model, while
    `fusion=channel gaze=none` is still refused."""
    from hydra.utils import get_class

    if cfg.gaze.get("source") != AUTO:
        return cfg.gaze.get("source")
    scale = cfg.reward.get("gaze_scale", 0.0)
    rewarded = isinstance(scale, int | float) and not isinstance(scale, bool) and scale > 0
    uses_gaze = bool(getattr(get_class(cfg.fusion._target_), "uses_gaze", False))
    with open_dict(cfg):
        cfg.gaze.source = "learned" if uses_gaze or rewarded else "none"
        if cfg.gaze.source == "learned":
            cfg.gaze._target_ = f"{LearnedGaze.__module__}.{LearnedGaze.__qualname__}"
    return cfg.gaze.source


def resolve_gaze(cfg: DictConfig) -> str:
    """Resolve the gaze block once, in place: `gaze.source=auto` becomes a source, and a
    learned source's `gaze.checkpoint` (a run dir or `auto`) becomes the absolute path of the
    gaze.pt it names. The run's config then says which model it used, and every later step
    (the env, the checkpoint, eval) reads that path instead of looking it up again.
    Resolving a resolved config changes nothing."""
    source = resolve_auto_source(cfg)
    if source == "learned":
        path = resolve_gaze_checkpoint(
            cfg.gaze.get("checkpoint"),
            runs_dir=str(OmegaConf.select(cfg, "paths.runs_dir") or "runs"),
        )
        with open_dict(cfg):
            cfg.gaze.checkpoint = str(path.resolve())
    return source


def make_gaze_source(
    gaze_cfg: DictConfig,
    resolution: int,
    seed: int,
    runs_dir: str = "runs",
    device: torch.device | str = "cpu",
) -> GazeSource | None:
    """The gaze source of `gaze_cfg` (the class its `_target_` names); a learned model runs on
    `device`. None for gaze.source=none."""
    cls = gaze_class(gaze_cfg)
    if cls is None:
        return None
    return cls.from_config(gaze_cfg, resolution, seed, runs_dir=runs_dir, device=device)


# The classes of the shipped sources, for run configs recorded before each conf/gaze/*.yaml
# named its class: they have only `source`.
_RECORDED_BY_NAME = {
    "learned": "LearnedGaze",
    "saliency": "SaliencyGaze",
    "observer": "ObserverGaze",
}


def gaze_class(gaze_cfg: DictConfig) -> type[GazeSource] | None:
    """The GazeSource subclass a gaze node names by `_target_` (None for source none)."""
    from hydra.utils import get_class

    source = gaze_cfg.get("source")
    if source == "none":
        return None
    target = gaze_cfg.get("_target_")
    if target is None:
        if source not in _RECORDED_BY_NAME:
            raise ConfigError(f"gaze.source={source!r}: must be one of {', '.join(SOURCES)}")
        target = f"{__name__}.{_RECORDED_BY_NAME[source]}"
    try:
        cls = get_class(str(target))
    except Exception as e:  # Hydra's ImportError / ValueError for an unknown path
        raise ConfigError(f"gaze._target_={target!r}: not an importable class ({e})") from e
    if not (isinstance(cls, type) and issubclass(cls, GazeSource)):
        raise ConfigError(f"gaze._target_={target!r}: not a {__name__}.GazeSource subclass")
    return cls


def quantize_gaze(heat: torch.Tensor) -> torch.Tensor:
    """Heatmaps (..., H, W) in [0, 1] as the policy sees them: uint8 (..., 1, H, W), 255 = 1.0."""
    return (heat.clamp(0, 1) * 255).round().to(torch.uint8).unsqueeze(-3)


def gaze_iou(gaze: torch.Tensor, mask: torch.Tensor, threshold: float) -> torch.Tensor:
    """IoU of the thresholded heatmap with the target mask, per frame (0 where both are empty)."""
    return iou_at(gaze.float(), mask.float(), threshold=threshold).float().reshape(gaze.shape[0])


class GazeTransform(Transform):
    """Adds `gaze` to every observation and, optionally, the gaze-alignment reward.

    `shaping="dense"` (the seed's): + scale * IoU(gaze, target) on every non-success step. An
    agent can collect that by keeping the target in view without ever reaching it, which pays
    more than the success bonus once the gaze model is good (docs/results/fusion_complexity).
    `shaping="potential"`: + gamma * Φ(s') - Φ(s) with Φ = scale * IoU and Φ = 0 at success, a
    potential-based shaping (Ng et al. 1999) of the same signal: over an episode it sums to
    -Φ(s_0) plus, where the episode is cut by the time limit, gamma * Φ of its last frame, so
    it cannot be farmed and leaves the optimal policy unchanged. Φ(s) travels with each
    observation (`POTENTIAL_KEY`)."""

    def __init__(
        self,
        source: GazeSource,
        reward_scale: float = 0.0,
        threshold: float = 0.3,
        shaping: str = "dense",
        gamma: float = 1.0,
    ):
        if shaping not in GAZE_SHAPINGS:
            raise ValueError(f"shaping={shaping!r}: must be one of {', '.join(GAZE_SHAPINGS)}")
        self.potential = shaping == "potential" and float(reward_scale) > 0
        out_keys = ["gaze", POTENTIAL_KEY] if self.potential else ["gaze"]
        super().__init__(in_keys=["pixels"], out_keys=out_keys)
        self.source, self.reward_scale, self.threshold = (
            source,
            float(reward_scale),
            float(threshold),
        )
        self.gamma = float(gamma)

    def annotate(self, td: TensorDictBase) -> torch.Tensor:
        """Write `gaze` (uint8) next to `pixels` in `td`; return the float heatmaps (N, H, W)
        that it quantises, for the gaze reward and for eval's gaze-object IoU."""
        pixels = td["pixels"]
        heat = self.source(
            pixels.reshape(-1, *pixels.shape[-3:]), td.reshape(-1) if td.batch_dims else td
        )
        td["gaze"] = quantize_gaze(heat).reshape(*pixels.shape[:-3], 1, *pixels.shape[-3:-1])
        return heat

    def _phi(self, td: TensorDictBase, heat: torch.Tensor) -> torch.Tensor:
        """Φ of each observation in td, shaped like its reward: (..., 1)."""
        mask = td["target_mask"].reshape(heat.shape)
        phi = self.reward_scale * gaze_iou(heat, mask, self.threshold)
        return phi.reshape(*td.batch_size, 1)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        if not self.potential:
            return self._call(next_tensordict)
        heat = self.annotate(next_tensordict)
        phi = self._phi(next_tensordict, heat)
        success = next_tensordict["success"].reshape(phi.shape)
        shaping = torch.where(success, torch.zeros_like(phi), self.gamma * phi)
        shaping = shaping - tensordict[POTENTIAL_KEY].reshape(phi.shape)
        reward = next_tensordict["reward"]
        next_tensordict["reward"] = reward + shaping.reshape(reward.shape)
        next_tensordict[POTENTIAL_KEY] = phi
        return next_tensordict

    def _call(self, next_td: TensorDictBase) -> TensorDictBase:
        if self.potential:
            raise RuntimeError("reward.gaze_shaping=potential needs each step's observation: _step")
        heat = self.annotate(next_td)
        if self.reward_scale > 0:
            bonus = self._phi(next_td, heat).reshape(-1)
            not_success = ~next_td["success"].reshape(-1)
            next_td["reward"] = next_td["reward"] + (bonus * not_success).reshape(
                next_td["reward"].shape
            )
        return next_td

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        heat = self.annotate(tensordict_reset)
        if self.potential:
            tensordict_reset[POTENTIAL_KEY] = self._phi(tensordict_reset, heat)
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        pix = observation_spec["pixels"]
        *lead, h, w, _ = pix.shape
        observation_spec["gaze"] = Bounded(
            0, 255, shape=(*lead, 1, h, w), dtype=torch.uint8, device=pix.device
        )
        if self.potential:
            observation_spec[POTENTIAL_KEY] = Unbounded(
                shape=(*lead, 1), dtype=torch.float32, device=pix.device
            )
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        self.annotate(tensordict)
        return tensordict


def make_gaze_transform(
    cfg: DictConfig, seed: int, device: torch.device | str = "cpu"
) -> GazeTransform | None:
    """The gaze transform of a train-ppo config (its `gaze` and `reward` blocks), or None for
    `gaze=none`. Training puts it on the batched env; eval calls its `annotate` on each batch
    of observations, so both quantise and reward the same way."""
    source = make_gaze_source(
        cfg.gaze,
        int(cfg.env.resolution),
        seed,
        runs_dir=str(OmegaConf.select(cfg, "paths.runs_dir") or "runs"),
        device=device,
    )
    if source is None:
        return None
    reward = cfg.reward
    return GazeTransform(
        source,
        reward.get("gaze_scale", 0.0),
        reward.get("gaze_threshold", 0.3),
        shaping=reward.get("gaze_shaping", "dense"),
        gamma=reward.get("shaping_gamma", 1.0),
    )


def needs(cfg: DictConfig) -> dict[str, Any]:
    """What the env must emit for this config's gaze source and reward."""
    cls = gaze_class(cfg.gaze)
    scale = float(cfg.reward.get("gaze_scale", 0.0) or 0.0)
    return {
        "with_mask": scale > 0 or bool(cls and cls.needs_mask),
        "with_segmentation": bool(cls and cls.needs_segmentation),
    }
