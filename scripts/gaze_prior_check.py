"""Train vs held-out AUC-Judd of a train-gaze run, the effect of mixing a centre prior (the
training set's mean map) or each view's Itti-Koch saliency (one of the synthetic observer's
own components) into its predictions or blurring them, where the held-out gap to
the observer's ceiling lies (views with the target in sight and views without it), and what
the observer's own density scores when coarsened or blurred: the most a model that predicts
at that stride, or one trained on maps of that blur (loss=kl, mse), could reach
(docs/results/gaze).

    python scripts/gaze_prior_check.py runs/train-gaze/<run>   # a run that wrote kitchen_gaze/
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from gazebench.gaze.data.kitchen_gaze import read_observer_maps
from gazebench.gaze.data.salicon import SaliconDataset
from gazebench.gaze.metrics import auc_judd, cc
from gazebench.gaze.models import from_checkpoint
from gazebench.gaze.saliency import itti_koch_saliency_batch


def _split(root: Path, split: str, resolution: int):
    # sigma_px only blurs fixations where a set has no maps; the generated one has them
    ds = SaliconDataset(root, split, use_maps=True, resolution=resolution, sigma_px=19.0)
    images, maps, fixations = zip(*[ds[i] for i in range(len(ds))], strict=True)
    return torch.stack(images), torch.stack(maps)[:, 0], torch.stack(fixations)[:, 0]


def _blur(maps: torch.Tensor, sigma: float) -> torch.Tensor:
    """(N, H, W) maps, each Gaussian-blurred by sigma pixels."""
    return torch.from_numpy(np.stack([cv2.GaussianBlur(m, (0, 0), sigma) for m in maps.numpy()]))


def _normalise(p: torch.Tensor) -> torch.Tensor:
    return p / p.sum(dim=(1, 2), keepdim=True).clamp_min(1e-12)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("run", type=Path, help="a train-gaze run dir with its kitchen_gaze/ set")
    args = ap.parse_args()
    torch.set_num_threads(1)
    model = from_checkpoint(args.run / "gaze.pt", kind="image").eval()
    res = int(model.init_kwargs["resolution"])
    xt, ht, ft = _split(args.run / "kitchen_gaze", "train", res)
    xv, hv, fv = _split(args.run / "kitchen_gaze", "val", res)
    with torch.no_grad():
        pt = torch.cat([model(xt[i : i + 50]) for i in range(0, len(xt), 50)])[:, 0]
        pv = torch.cat([model(xv[i : i + 50]) for i in range(0, len(xv), 50)])[:, 0]
    prior = ht.mean(0)
    prior = prior / prior.sum()
    print("mix  train_auc_judd  val_auc_judd  val_cc")
    for eps in (0.0, 0.02, 0.05, 0.1, 0.2, 0.3):
        mt = (1 - eps) * _normalise(pt) + eps * prior
        mv = (1 - eps) * _normalise(pv) + eps * prior
        print(
            f"{eps:4.2f}  {np.nanmean(auc_judd(mt, ft)):14.3f}  {np.nanmean(auc_judd(mv, fv)):12.3f}"
            f"  {float(cc(mv, hv).mean()):6.3f}"
        )
    print(f"the prior alone, val AUC-Judd: {np.nanmean(auc_judd(prior.expand_as(pv), fv)):.3f}")
    # images are float RGB in [0, 1]; the observer computed saliency on the uint8 view
    rgb = np.round(xv.permute(0, 2, 3, 1).numpy() * 255).astype(np.uint8)
    saliency = _normalise(torch.from_numpy(np.asarray(itti_koch_saliency_batch(rgb), np.float32)))
    print(f"Itti-Koch saliency alone, val AUC-Judd: {np.nanmean(auc_judd(saliency, fv)):.3f}")
    for eps in (0.05, 0.1, 0.2, 0.3):
        mv = (1 - eps) * _normalise(pv) + eps * saliency
        print(
            f"saliency mix {eps:4.2f}, val AUC-Judd: {np.nanmean(auc_judd(mv, fv)):.3f}"
            f"  CC {float(cc(mv, hv).mean()):.3f}"
        )
    for sigma in (1.0, 2.0, 4.0):
        blurred = _blur(pv, sigma)
        print(
            f"blurred (sigma {sigma:g} px), val AUC-Judd: {np.nanmean(auc_judd(blurred, fv)):.3f}"
        )
    # the gap to the observer's own density, split by whether the target is in view
    root = args.run / "kitchen_gaze"
    val = SaliconDataset(root, "val", use_maps=True, resolution=res, sigma_px=19.0)
    maps = read_observer_maps(val)
    if maps is None:
        return
    with open(root / "kitchen_gaze.csv", newline="") as f:
        visible = {r["name"]: float(r["target_visible_fraction"]) > 0 for r in csv.DictReader(f)}
    seen = np.array([visible[p.stem] for p in val.image_paths])
    ours, ceiling = auc_judd(pv, fv).numpy(), auc_judd(maps[0][:, 0].float(), fv).numpy()
    density = maps[0].float()
    print(f"the observer's density, val AUC-Judd: {np.nanmean(ceiling):.3f}")
    for stride in (2, 4, 8):  # averaged into stride x stride cells, resized back bilinearly
        coarse = F.interpolate(
            F.avg_pool2d(density, stride),
            size=density.shape[-2:],
            mode="bilinear",
            align_corners=False,
        )[:, 0]
        print(f"  averaged at stride {stride}: {np.nanmean(auc_judd(coarse, fv)):.3f}")
    for sigma in (1.0, 2.0, 3.0):
        blurred = _blur(density[:, 0], sigma)
        print(f"  blurred, sigma {sigma:g} px: {np.nanmean(auc_judd(blurred, fv)):.3f}")
    print("views               n  val_auc_judd  observer_ceiling")
    for name, rows in (("target in view", seen), ("target not in view", ~seen)):
        print(
            f"{name:<18} {int(rows.sum()):3d}  {np.nanmean(ours[rows]):12.3f}"
            f"  {np.nanmean(ceiling[rows]):16.3f}"
        )


if __name__ == "__main__":
    main()
