"""Peek-a-bot's two tables as presets (issue 9 §5): they compose and validate in both
profiles, and Table 3's preset runs one factor at a time, with the paper's numbers in their own
labelled column and its comparison at the baseline."""

from __future__ import annotations

import csv
import urllib.error
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf

from gazebench.runtime.errors import ConfigError
from gazebench.tasks import ablate

SHORT = "ablation.base=['experiment=peekabot_short']"
# Table 2's box study in the CPU profile: the short agent on small wide frames
SHORT_BOXES = (
    "ablation.studies.boxes.base=['experiment=peekabot_short','env.width=128','env.height=16',"
    "'env.fov_deg=90']"
)


@pytest.fixture(autouse=True)
def offline_hub(tmp_path, monkeypatch):
    """An empty torch hub cache and no network: what `imagenet` finds on a fresh machine."""
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))

    def offline(*a, **k):
        raise urllib.error.URLError("offline")

    monkeypatch.setattr(torch.hub, "download_url_to_file", offline)


@pytest.mark.parametrize("preset", ["peekabot_rl", "peekabot_backbones"])
def test_the_presets_validate_in_the_cpu_profile(tiny_cfg, preset):
    boxes = [SHORT_BOXES] if preset == "peekabot_backbones" else []
    cfg = tiny_cfg([f"ablation={preset}", SHORT, *boxes, "ablation.seeds=1"], config_name="ablate")
    ablate.validate(cfg)
    ab = cfg.ablation
    assert ab.kind == ("ofat" if preset == "peekabot_rl" else "grid")


def test_table_2_has_a_detector_and_the_oracle_on_the_papers_detector_frames(tiny_cfg):
    cfg = tiny_cfg(["ablation=peekabot_backbones"], config_name="ablate")
    boxes = cfg.ablation.studies.boxes
    assert {"fasterrcnn_mobilenet_v3", "oracle_boxes"} <= set(boxes.grid.backbone)
    assert {"env.width=1024", "env.height=128", "env.fov_deg=90"} <= set(boxes.base)
    assert boxes.metrics.blindness == "eval/blindness"
    # offline, the detector's COCO weights stop the grid before its first cell
    with pytest.raises(ConfigError, match="fasterrcnn_mobilenet_v3_large_fpn's weights are not"):
        ablate.validate(cfg)


def test_the_paper_profile_offline_stops_before_any_run_naming_the_weights(tiny_cfg):
    cfg = tiny_cfg(["ablation=peekabot_rl"], config_name="ablate")
    with pytest.raises(ConfigError, match="swin_v2_t's weights are not in torch's cache"):
        ablate.validate(cfg)


@pytest.mark.slow  # 3 short PPO runs with memory and a frozen ResNet18
def test_table_3_runs_one_factor_at_a_time_with_the_papers_column(tiny_cfg):
    cfg = tiny_cfg(
        [
            "ablation=peekabot_rl",
            SHORT,
            "ablation.seeds=2",
            "ablation.eval_episodes=1",
            "overrides=['debug=tiny','train.total_frames=128']",
        ],
        config_name="ablate",
    )
    # two of Table 3's factors (a dict override would merge into the preset's grid)
    cfg.ablation.grid = OmegaConf.create(
        {"policy.memory": ["lstm", "none"], "env.fov_deg": [30, 90]}
    )
    ablate.validate(cfg)
    result = ablate.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    assert result["runs"] == 3 * 2  # baseline, memory off, FOV 90; two seeds each
    md = (run_dir / "ablation.md").read_text()
    header = md.splitlines()[2]
    assert "episode_length (paper: UE5, 1500 steps, RTX 4090)" in header
    rows = {
        (r["policy.memory"], r["env.fov_deg"]): r
        for r in csv.DictReader((run_dir / "ablation.csv").open())
    }
    assert set(rows) == {("lstm", "30"), ("none", "30"), ("lstm", "90")}
    lines = md.splitlines()[4:7]
    paper = {
        tuple(c.strip() for c in ln.split("|")[1:3]): ln.split("|")[-2].strip() for ln in lines
    }
    assert paper == {("lstm", "30"): "23.0", ("none", "30"): "37.9", ("lstm", "90"): "25.9"}
    # the memory comparison is made at the baseline FOV only, where both cells ran
    tests = list(csv.DictReader((run_dir / "ablation_tests.csv").open()))
    assert len(tests) == 1 and tests[0]["env.fov_deg"] == "30"
    assert int(tests[0]["n_a"]) == int(tests[0]["n_b"]) == 2
    cell = OmegaConf.load(next(run_dir.glob("*/config.yaml")))
    assert cell.backbone.frozen and cell.policy.memory in ("lstm", "none")
