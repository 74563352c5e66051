"""The env that PPO trains on: the batched KitchenSearch env plus, in the main process, the
gaze transform and (`backbone.frozen=true`) the frozen-feature transform.

This is the one place where transforms are put on the env. It sits above both
(`gazebench.envs` never imports `gazebench.gaze`), so train-ppo and bench build the same
env from the same config.
"""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, Transform

from gazebench.envs.factory import make_vector_env
from gazebench.models.frozen import FEATURES_KEY, FrozenFeatures

# (..., ) bool beside box features: the frame had no box at all (train/blindness, per rollout)
BLIND_KEY = "blind"


class FrozenFeatureTransform(Transform):
    """`pixels` (or the extractor's `input_key`, e.g. `segmentation` for oracle_boxes) ->
    `features` (float32, (..., out_dim)) through a frozen extractor, once per env step; the
    pixels (and that input) are dropped, so the rollout buffer holds features only."""

    def __init__(self, frozen: FrozenFeatures):
        self.boxes = hasattr(frozen.backbone, "blind")  # a detector or oracle_boxes
        out = [FEATURES_KEY, *([BLIND_KEY] if self.boxes else [])]
        super().__init__(in_keys=[frozen.input_key], out_keys=out)
        self.frozen = frozen
        self._drop = tuple(dict.fromkeys(("pixels", frozen.input_key)))

    def _featurize(self, td: TensorDictBase) -> TensorDictBase:
        feats = self.frozen(td[self.frozen.input_key])
        td.set(FEATURES_KEY, feats)
        if self.boxes:
            td.set(
                BLIND_KEY,
                self.frozen.blind(feats.reshape(-1, feats.shape[-1])).reshape(feats.shape[:-1]),
            )
        for key in self._drop:
            del td[key]
        return td

    def _call(self, next_td: TensorDictBase) -> TensorDictBase:
        return self._featurize(next_td)

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        return self._featurize(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._featurize(tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        pix = observation_spec["pixels"]
        lead = pix.shape[:-3]
        observation_spec[FEATURES_KEY] = Unbounded(
            shape=(*lead, self.frozen.out_dim), dtype=torch.float32, device=pix.device
        )
        if self.boxes:
            observation_spec[BLIND_KEY] = Categorical(
                2, shape=tuple(lead), dtype=torch.bool, device=pix.device
            )
        for key in self._drop:
            del observation_spec[key]
        return observation_spec


class MemoryCarry(Transform):
    """Exact resume for memory policies. At a rollout's start the collector's carried step
    holds each env's `is_init` and recurrent state; a checkpoint keeps them (`PPOState.
    memory_carry`), and after `load` the next reset (the one that restores the envs) writes them
    back instead of InitTracker's all-True and the primer's zeros."""

    def __init__(self, keys: tuple[str, ...]):
        super().__init__(in_keys=[], out_keys=[])
        self.keys = keys
        self._pending: dict[str, torch.Tensor] | None = None

    def load(self, carry: dict[str, torch.Tensor] | None) -> None:
        self._pending = carry

    def _reset(
        self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        if self._pending is not None:
            for key in ("is_init", *self.keys):
                tensordict_reset.set(key, self._pending[key].clone())
            self._pending = None
        return tensordict_reset


def memory_transforms(cfg: DictConfig) -> list[Transform]:
    """For `policy.memory=lstm|gru`: InitTracker (`is_init`), TorchRL's primer of the
    recurrent state (zeros at every reset) and the resume carry."""
    from torchrl.envs import InitTracker

    from gazebench.models.policy import MEMORY_STATE_KEYS, memory_module

    kind = str(OmegaConf.select(cfg, "policy.memory", default="none") or "none")
    if kind == "none":
        return []
    size = int(OmegaConf.select(cfg, "policy.memory_size", default=128))
    primer = memory_module(kind, 1, size).make_tensordict_primer()
    return [InitTracker(), primer, MemoryCarry(MEMORY_STATE_KEYS[kind])]


def memory_carry_of(env: EnvBase) -> MemoryCarry | None:
    transform = getattr(env, "transform", None)
    for t in getattr(transform, "transforms", [transform]):
        if isinstance(t, MemoryCarry):
            return t
    return None


def make_ppo_env(
    cfg: DictConfig,
    seed: int,
    device: Any = "cpu",
    frozen: FrozenFeatures | None = None,
    **overrides: Any,
) -> EnvBase:
    """The batched env plus, when `gaze` is set, the gaze transform in this (the main) process,
    and with `backbone.frozen=true` the features of `frozen` (the actor-critic's extractor).

    The envs render on the CPU; a learned gaze model runs on `device` (the policy's)."""
    from torchrl.envs import Compose, TransformedEnv

    from gazebench.gaze.provider import make_gaze_transform, needs
    from gazebench.models.factory import backbone_input, is_frozen

    emit = needs(cfg)
    if backbone_input(cfg) == "segmentation":  # oracle_boxes reads the env's segmentation
        emit["with_segmentation"] = True
    env = make_vector_env(cfg.env, cfg.reward, seed=seed, **emit, **overrides)
    transforms: list[Transform] = []
    gaze = make_gaze_transform(cfg, seed, device=device)
    if gaze is not None:
        transforms.append(gaze)
    if is_frozen(cfg):
        if frozen is None:
            raise ValueError("backbone.frozen=true: pass the actor-critic's frozen extractor")
        transforms.append(FrozenFeatureTransform(frozen))
    transforms += memory_transforms(cfg)
    if not transforms:
        return env
    return TransformedEnv(env, transforms[0] if len(transforms) == 1 else Compose(*transforms))
