"""Box observations and wide frames (issue 9 §3): the detectors' and the oracle's flat box vector,
`blindness` in eval, and `env.width`/`env.height` frames whose target mask still matches the
segmentation render."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from gazebench.envs.kitchen import make_kitchen_env
from gazebench.envs.part_kinds import KIND_CODE, PART_KINDS, part_kind_map
from gazebench.models.backbones import DetectorBackbone, OracleBoxes
from gazebench.models.backbones.detectors import BOX_FIELDS, COCO_CLASSES
from gazebench.models.factory import make_frozen_features
from gazebench.models.frozen import FrozenFeatures


def _slots(net, feats: torch.Tensor) -> torch.Tensor:
    return feats.reshape(feats.shape[0], net.top_k, BOX_FIELDS + net.num_classes)


def test_the_box_vector_is_top_k_by_score_normalised_one_hot_and_zero_filled():
    net = OracleBoxes(top_k=3)
    boxes = [
        torch.tensor([[0.0, 0.0, 10.0, 5.0], [20.0, 10.0, 40.0, 20.0], [5, 5, 6, 6], [1, 1, 2, 2]]),
        torch.zeros(0, 4),
    ]
    scores = [torch.tensor([0.5, 0.9, 0.1, 0.7]), torch.zeros(0)]
    labels = [torch.tensor([3, 7, 1, 2]), torch.zeros(0, dtype=torch.long)]
    feats = net.encode(boxes, scores, labels, height=20, width=40)
    assert feats.shape == (2, net.out_dim) and net.out_dim == 3 * (5 + len(PART_KINDS))
    s = _slots(net, feats)
    # highest score first; the lowest-scored fourth box falls outside the top 3
    assert s[0, :, 4].tolist() == pytest.approx([0.9, 0.7, 0.5])
    assert s[0, 0, :4].tolist() == pytest.approx([0.5, 0.5, 0.5, 0.5])  # x, y, w, h fractions
    assert s[0, 2, :4].tolist() == pytest.approx([0.0, 0.0, 0.25, 0.25])
    assert [int(torch.argmax(s[0, k, 5:])) for k in range(3)] == [7, 2, 3]
    assert s[0, :, 5:].sum(dim=1).tolist() == [1.0, 1.0, 1.0]
    assert torch.equal(feats[1], torch.zeros(net.out_dim))  # nothing detected: zeros
    assert net.blind(feats).tolist() == [False, True]


def _frame_with_target(resolution=64, **kw):
    """A KitchenSearch view in which the target is visible (the greedy oracle walks there)."""
    from gazebench.algos.evaluation import oracle_policy

    env = make_kitchen_env(resolution=resolution, start_max_geodesic_m=2.0, layout_seed=3, **kw)
    _, info = env.reset(seed=0)
    act = oracle_policy([env])
    for _ in range(60):
        if info["target_mask"].sum() >= 20:
            return env, info
        _, _, term, trunc, info = env.step(int(act(None, [info], [0])[0]))
        assert not (term and not info["target_mask"].any())
    raise AssertionError("the oracle never brought the target into view")


def test_oracle_boxes_box_each_visible_object_and_the_target_where_its_pixels_are():
    env, info = _frame_with_target()
    seg = part_kind_map(env)
    net = OracleBoxes(top_k=10, min_pixels=4)
    frozen = FrozenFeatures(net)
    feats = frozen(torch.from_numpy(seg.astype(np.int32))[None])
    s = _slots(net, feats)[0]
    present = s[:, 4] > 0
    assert present.any() and not net.blind(feats)[0]
    kinds = {PART_KINDS[int(torch.argmax(row[5:]))] for row in s[present]}
    assert not kinds & {"floor", "ceiling", "wall"}  # structure is not boxed
    assert "target" in kinds
    # the target's box is the bounding box of its largest region of target pixels
    row = next(r for r in s[present] if PART_KINDS[int(torch.argmax(r[5:]))] == "target")
    ys, xs = np.nonzero(seg == KIND_CODE["target"])
    h, w = seg.shape
    x0, y0, bw, bh = row[:4].tolist()
    assert x0 * w <= xs.min() + 1e-4 and y0 * h <= ys.min() + 1e-4
    assert (x0 + bw) * w >= xs.max() + 1 - 1e-4 or (y0 + bh) * h >= ys.max() + 1 - 1e-4
    env.close()


def test_a_detector_builds_at_the_frames_own_size_loads_a_weights_file_and_gives_boxes(tmp_path):
    torch.manual_seed(0)
    net = DetectorBackbone("retinanet_resnet50_fpn", resolution=(32, 96), score_threshold=0.0)
    assert net.net.transform.min_size == (32,) and net.net.transform.max_size == 96
    path = tmp_path / "retinanet.pt"
    torch.save(net.net.state_dict(), path)
    loaded = DetectorBackbone(
        "retinanet_resnet50_fpn", resolution=(32, 96), weights=str(path), score_threshold=0.0
    )
    assert loaded.weights_source == str(path)
    frozen = FrozenFeatures(loaded)
    pixels = torch.randint(0, 256, (2, 32, 96, 3), dtype=torch.uint8)
    feats = frozen(pixels)
    assert feats.shape == (2, 10 * (5 + COCO_CLASSES)) and torch.isfinite(feats).all()
    s = _slots(loaded, feats)
    # a random-init RetinaNet scores every anchor ~0.05: with no threshold it boxes something
    assert (s[..., 4] > 0).any()
    found = s[s[..., 4] > 0]
    assert ((found[:, :4] >= 0) & (found[:, :4] <= 1 + 1e-6)).all()
    assert torch.equal(found[:, 5:].sum(dim=1), torch.ones(len(found)))
    # the detector stays in eval mode (torchvision's would need targets in train mode)
    loaded.train()
    assert not loaded.net.training


def test_a_detector_file_for_another_architecture_is_refused_naming_keys(tmp_path):
    from gazebench.models.backbones import NatureCNN
    from gazebench.runtime.errors import ConfigError

    torch.save(NatureCNN(resolution=32).state_dict(), tmp_path / "cnn.pt")
    with pytest.raises(ConfigError, match="not a fasterrcnn_mobilenet_v3_large_fpn state dict"):
        DetectorBackbone(resolution=32, weights=str(tmp_path / "cnn.pt"))


@pytest.mark.parametrize(("w", "h"), [(96, 24), (24, 64)])
def test_wide_frames_render_at_their_size_and_the_target_mask_matches_segmentation(w, h):
    env, info = _frame_with_target(resolution=48, width=w, height=h)
    assert env.observation_space.shape == (h, w, 3)
    assert info["target_mask"].shape == (h, w)
    agree = []
    for _ in range(12):
        mask = info["target_mask"]
        seg = env.unwrapped.renderer.segmentation_mask()
        if mask.any() or seg.any():
            agree.append((mask & seg).sum() / (mask | seg).sum())
        _, _, term, trunc, info = env.step(1)  # rotate: the target moves across the frame
        if term or trunc:
            break
    assert agree and np.mean(agree) > 0.95
    env.close()


def test_a_square_frame_is_unchanged_by_the_width_and_height_keys():
    a = make_kitchen_env(resolution=32, layout_seed=3)
    b = make_kitchen_env(resolution=32, width=32, height=32, layout_seed=3)
    oa, _ = a.reset(seed=1)
    ob, _ = b.reset(seed=1)
    assert np.array_equal(oa, ob)
    for act in (0, 1, 0, 2):
        assert np.array_equal(a.step(act)[0], b.step(act)[0])
    a.close()
    b.close()


def test_oracle_boxes_train_on_wide_frames_and_eval_reports_blindness(tiny_cfg):
    from gazebench.tasks import evaluate, train_ppo

    wide = ["backbone=oracle_boxes", "gaze=none", "env.width=64", "env.height=16"]
    cfg = tiny_cfg([*wide, "train.total_frames=128"], sub="train")
    assert make_frozen_features(cfg).input_key == "segmentation"
    train_ppo.run(cfg)
    run = Path(cfg.paths.output_dir)
    # training logs the rollout's share of box-less frames, as eval does
    rows = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert all(0.0 <= r["train/blindness"] <= 1.0 for r in rows)
    assert 0.0 < np.mean([r["train/blindness"] for r in rows]) < 1.0
    from gazebench.tasks.train_ppo import load_policy_checkpoint

    assert load_policy_checkpoint(str(run))["config"]["env"]["width"] == 64
    ev = tiny_cfg([f"checkpoint={run}", "episodes=4", "threads=1"], "eval", "eval")
    evaluate.run(ev)
    out = json.loads((Path(ev.paths.output_dir) / "eval.json").read_text())
    b = out["metrics"]["eval/blindness"]
    eps = out["episodes"]
    assert b == pytest.approx(np.mean([e["blind_steps"] / e["length"] for e in eps]))
    assert 0.0 < b < 1.0  # some views show objects, some (a wall, close up) none
    assert all(0 <= e["blind_steps"] <= e["length"] for e in eps)
    _export_plays_as_the_checkpoint(tiny_cfg, run)


def _export_plays_as_the_checkpoint(tiny_cfg, run: Path) -> dict:
    """export onnx of a box policy: the graph starts at the box vector, the box backbone's
    weights go beside it, and eval of the export plays the checkpoint's episodes exactly."""
    from gazebench.tasks import evaluate, export
    from gazebench.tasks.train_ppo import load_policy_checkpoint

    ex = tiny_cfg([f"checkpoint={run}"], "export", "export")
    assert export.run(ex)["export/max_abs_diff"] <= 1e-4
    onnx = Path(ex.paths.output_dir) / "policy.onnx"
    assert (onnx.parent / export.BOX_FEATURES_FILE).is_file()
    state = export.onnx_policy_state(onnx)
    assert state["inputs"][0] == "features"
    saved = {
        k.removeprefix("frozen."): v
        for k, v in load_policy_checkpoint(str(run))["model"].items()
        if k.startswith("frozen.")
    }
    rebuilt = state["frozen"].state_dict()
    assert rebuilt.keys() == saved.keys()
    assert all(torch.equal(rebuilt[k], saved[k]) for k in saved)
    results = {}
    for name, ckpt in (("pytorch", run), ("onnx", onnx)):
        ev = tiny_cfg(
            [f"checkpoint={ckpt}", "episodes=3", "policy_mode=greedy", "threads=1"],
            f"ev_{name}",
            "eval",
        )
        evaluate.validate(ev)
        results[name] = evaluate.run(ev)
    for key in ("eval/success_rate", "eval/episode_length", "eval/blindness"):
        assert results["onnx"][key] == results["pytorch"][key], key
    # without the weights beside it, eval of the export says what is missing
    from gazebench.runtime.errors import CheckpointError

    (onnx.parent / export.BOX_FEATURES_FILE).unlink()
    with pytest.raises(CheckpointError, match="needs box_features.pt beside it"):
        export.onnx_policy_state(onnx)
    return results


@pytest.mark.slow  # a RetinaNet forward per env step: ~30 s
def test_a_detector_policy_exports_with_its_frozen_weights_and_evals_as_the_checkpoint(tiny_cfg):
    from gazebench.tasks import train_ppo

    det = ["backbone=retinanet_resnet50", "backbone.score_threshold=0.0", "gaze=none"]
    cfg = tiny_cfg([*det, "env.width=64", "env.height=16", "train.total_frames=64"], sub="train")
    train_ppo.validate(cfg)
    train_ppo.run(cfg)
    results = _export_plays_as_the_checkpoint(tiny_cfg, Path(cfg.paths.output_dir))
    # a random-init RetinaNet with no score threshold boxes something on most frames
    assert results["onnx"]["eval/blindness"] < 1.0
