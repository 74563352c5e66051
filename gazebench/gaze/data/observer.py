"""A synthetic observer for KitchenSearch: where a person searching for the target would look.

This is an honest stand-in for eye-tracking data, not a model fitted to any. No human gaze
was recorded in these kitchens, so fixations are drawn from a documented mixture that uses
the env's privileged knowledge of what each pixel shows. Its four components follow what
studies of real visual search report:

- **target** (when visible): once the target is in view, searchers fixate it (Zelinsky 2008;
  Castelhano & Heaven 2010). Uniform over the target's pixels.
- **context**: people look where such targets usually are, "countertops, not floors"
  (Torralba et al. 2006, contextual guidance; Castelhano & Heaven 2010). A density over the
  pixels of task-context surfaces, each part kind with its own weight (`context_kinds`).
- **salient**: bottom-up conspicuity draws fixations too (Itti & Koch 2000). The Itti-Koch
  saliency of the frame (`gazebench.gaze.saliency`) on the pixels of object kinds
  (`salient_kinds`); on the whole frame when no part-kind map is given.
- **centre**: the central fixation bias (Tatler 2007): an isotropic Gaussian at the frame
  centre, sigma = `centre_sigma` x the frame side.

A fixation picks a component with probability proportional to its weight (components
without support in this frame, e.g. the target when it is out of view, drop out and the
rest are renormalised), then a pixel from that component's density, then a uniform point in
the pixel. A heatmap is the observer's fixations marked, blurred by `blur_sigma_px` and
max-normalised (`gazebench.gaze.heatmap.fixation_heatmap`, the one home of that recipe).

The part-kind map is (H, W) int codes into `PART_KINDS` (`NO_PART` = -1 for nothing), as
`part_kind_map(env)` renders it from the env's segmentation pass. Without one (None) the
context component is left out and saliency covers the whole frame, which suits a PPO loop
that does not render segmentations.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

# The part kinds and their per-pixel map are the env's (one home: gazebench.envs.part_kinds);
# re-exported here, where the observer's context and salient components use them.
from gazebench.envs.part_kinds import KIND_CODE, NO_PART, PART_KINDS, part_kind_map
from gazebench.gaze.heatmap import fixation_heatmaps
from gazebench.gaze.saliency import itti_koch_saliency_batch

COMPONENTS = ("target", "context", "salient", "centre")


def _kind_weights(weights: Mapping[str, float], field: str) -> np.ndarray:
    """Per-code weights (len(PART_KINDS),) from a {kind: weight} mapping."""
    table = np.zeros(len(PART_KINDS), dtype=np.float64)
    for kind, w in weights.items():
        if kind not in KIND_CODE:
            raise ValueError(f"{field}: unknown part kind {kind!r}; known: {', '.join(PART_KINDS)}")
        if not float(w) >= 0.0:
            raise ValueError(f"{field}.{kind}={w!r}: must be >= 0")
        table[KIND_CODE[kind]] = float(w)
    return table


class KitchenObserver:
    """A seeded model of a person's fixations while searching a kitchen for the target.

    weights: the mixture weights of the components target, context, salient, centre (>= 0,
    not all 0). n_fixations: fixations per observer and frame. blur_sigma_px: the heatmap
    blur, in pixels of the frame. context_kinds: {part kind: weight} of task-context surfaces.
    salient_kinds: part kinds whose saliency counts as a salient object. centre_sigma: the
    centre bias' sigma as a fraction of the frame side. min_target_pixels: the target counts
    as visible from this many mask pixels. seed: the stream used when no rng is passed.
    """

    def __init__(
        self,
        weights: Mapping[str, float],
        n_fixations: int,
        blur_sigma_px: float,
        context_kinds: Mapping[str, float],
        salient_kinds: Sequence[str],
        centre_sigma: float,
        min_target_pixels: int = 1,
        seed: int = 0,
    ) -> None:
        if set(weights) != set(COMPONENTS):
            raise ValueError(
                f"weights: need exactly the components {', '.join(COMPONENTS)}, got "
                f"{', '.join(sorted(weights)) or 'none'}"
            )
        w = np.array([float(weights[c]) for c in COMPONENTS])
        if not np.all(w >= 0) or w.sum() <= 0:
            raise ValueError(f"weights={dict(weights)}: must be >= 0 and not all 0")
        if int(n_fixations) < 1:
            raise ValueError(f"n_fixations={n_fixations}: must be >= 1")
        if not float(blur_sigma_px) >= 0:
            raise ValueError(f"blur_sigma_px={blur_sigma_px}: must be >= 0")
        if not float(centre_sigma) > 0:
            raise ValueError(f"centre_sigma={centre_sigma}: must be > 0")
        self.weights = w
        self.n_fixations = int(n_fixations)
        self.blur_sigma_px = float(blur_sigma_px)
        self.context_weights = _kind_weights(context_kinds, "context_kinds")
        self.salient_weights = _kind_weights(dict.fromkeys(salient_kinds, 1.0), "salient_kinds")
        self.centre_sigma = float(centre_sigma)
        self.min_target_pixels = int(min_target_pixels)
        self.seed = int(seed)
        self._stream = np.random.default_rng(self.seed)
        self._centre_cache: dict[tuple[int, int], np.ndarray] = {}

    # -- the mixture -----------------------------------------------------------------------

    def _centre(self, h: int, w: int) -> np.ndarray:
        key = (h, w)
        if key not in self._centre_cache:
            sigma = self.centre_sigma * min(h, w)
            ys = (np.arange(h) + 0.5 - h / 2) ** 2
            xs = (np.arange(w) + 0.5 - w / 2) ** 2
            g = np.exp(-(ys[:, None] + xs[None, :]) / (2 * sigma**2)).ravel()
            self._centre_cache[key] = g / g.sum()
        return self._centre_cache[key]

    def densities(
        self,
        saliency: np.ndarray,
        part_kinds: np.ndarray | None,
        target_mask: np.ndarray | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per-component pixel densities (4, H*W), each summing to 1 or all 0 where the
        component has no support in this frame, and the renormalised weights (4,)."""
        h, w = saliency.shape
        dens = np.zeros((len(COMPONENTS), h * w), dtype=np.float64)
        if target_mask is not None:
            mask = np.asarray(target_mask, dtype=bool).ravel()
            if mask.sum() >= self.min_target_pixels:
                dens[0] = mask
        sal = np.asarray(saliency, dtype=np.float64).ravel()
        if part_kinds is None:
            dens[2] = sal
        else:
            codes = np.asarray(part_kinds).ravel().astype(np.int64)
            if codes.size and codes.max() >= len(PART_KINDS):
                raise ValueError(
                    f"part_kinds holds code {int(codes.max())}, but codes index PART_KINDS "
                    f"(0..{len(PART_KINDS) - 1}, -1 for nothing): pass part_kind_map(env), not "
                    "the renderer's raw geom ids"
                )
            known = codes >= 0
            on = np.zeros(h * w)
            on[known] = self.context_weights[codes[known]]
            dens[1] = on
            on = np.zeros(h * w)
            on[known] = self.salient_weights[codes[known]]
            dens[2] = sal * on
        dens[3] = self._centre(h, w)
        sums = dens.sum(axis=1)
        np.divide(dens, sums[:, None], out=dens, where=sums[:, None] > 0)
        weights = np.where(sums > 0, self.weights, 0.0)
        return dens, weights / weights.sum()  # the centre always has support

    def _sample(
        self, dens: np.ndarray, weights: np.ndarray, width: int, rng: np.random.Generator
    ) -> np.ndarray:
        counts = rng.multinomial(self.n_fixations, weights)
        points = []
        for c, count in enumerate(counts):
            if count:
                idx = rng.choice(dens.shape[1], size=count, p=dens[c])
                points.append(np.stack([idx % width, idx // width], axis=1).astype(np.float64))
        xy = np.concatenate(points)
        # A uniform point inside each chosen pixel: continuous coordinates, origin top-left.
        return xy + rng.random(xy.shape)

    def _generator(self, rng: np.random.Generator | None) -> np.random.Generator:
        return self._stream if rng is None else rng

    # -- public API ------------------------------------------------------------------------

    def fixations(
        self,
        rgb: np.ndarray,
        part_kinds: np.ndarray | None,
        target_mask: np.ndarray | None,
        rng: np.random.Generator | None = None,
        saliency: np.ndarray | None = None,
    ) -> np.ndarray:
        """(n_fixations, 2) x, y fixations of one observer on an (H, W, 3) uint8 frame.

        `saliency` may pass a precomputed Itti-Koch map of the frame; `rng` (default: the
        observer's own seeded stream) makes one observer's draws reproducible.
        """
        rgb = np.asarray(rgb)
        if saliency is None:
            saliency = itti_koch_saliency_batch(rgb[None])[0]
        dens, weights = self.densities(saliency, part_kinds, target_mask)
        return self._sample(dens, weights, rgb.shape[1], self._generator(rng))

    def heatmap(
        self,
        rgb: np.ndarray,
        part_kinds: np.ndarray | None,
        target_mask: np.ndarray | None,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """(H, W) float32 fixation heatmap in [0, 1] of one observer on one frame."""
        return self.heatmaps(
            np.asarray(rgb)[None],
            None if part_kinds is None else np.asarray(part_kinds)[None],
            None if target_mask is None else np.asarray(target_mask)[None],
            rng,
        )[0, 0]

    def heatmaps(
        self,
        frames: np.ndarray,
        part_kinds: np.ndarray | None,
        target_masks: np.ndarray | None,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """Batched heatmaps: (B, H, W, 3) uint8 frames, (B, H, W) part kinds or None,
        (B, H, W) bool target masks or None -> (B, 1, H, W) float32 in [0, 1].

        One saliency pass and one blur pass for the whole batch (the gaze=observer source of
        a vector env); one fixation set per frame.
        """
        frames = np.asarray(frames)
        if frames.ndim != 4 or frames.shape[-1] != 3:
            raise ValueError(f"frames must be (B, H, W, 3), got {frames.shape}")
        b, h, w = frames.shape[:3]
        rng = self._generator(rng)
        saliency = itti_koch_saliency_batch(frames)
        points = []
        for i in range(b):
            dens, weights = self.densities(
                saliency[i],
                None if part_kinds is None else part_kinds[i],
                None if target_masks is None else target_masks[i],
            )
            points.append(self._sample(dens, weights, w, rng))
        offsets = np.arange(b + 1) * self.n_fixations
        maps = fixation_heatmaps(
            np.concatenate(points), offsets, h, w, self.blur_sigma_px, normalize="max"
        )
        return maps[:, None]


def make_observer(
    cfg: Mapping[str, Any] | None, seed: int = 0, field: str = "observer"
) -> KitchenObserver:
    """A KitchenObserver from a config node like conf/observer/kitchen.yaml (built through its
    `_target_`, or from plain keyword arguments without one). None takes that file's values,
    with `seed` for its `${seed}`. A bad value is a one-line ConfigError naming `field`."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate
    from omegaconf import DictConfig, OmegaConf

    from gazebench.runtime.errors import ConfigError

    if cfg is None:  # conf/observer/kitchen.yaml, as train-ppo's gaze=observer composes it
        from gazebench.runtime.hydra_entry import composed_node

        cfg = composed_node(
            "train_ppo", "gaze.observer", ["gaze=observer", f"seed={int(seed)}"], resolve=True
        )
    node = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    try:
        if "_target_" in node:
            return instantiate(node)
        return KitchenObserver(**node)
    except (InstantiationException, TypeError, ValueError) as e:
        cause = e.__cause__ if isinstance(e, InstantiationException) and e.__cause__ else e
        detail = " ".join(str(cause).split())
        sep = "." if isinstance(cause, ValueError) else ": "
        raise ConfigError(f"{field}{sep}{detail}") from e


__all__ = [
    "COMPONENTS",
    "KIND_CODE",
    "KitchenObserver",
    "NO_PART",
    "PART_KINDS",
    "make_observer",
    "part_kind_map",
]
