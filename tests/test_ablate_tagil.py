"""The tiny TAGIL ablation: Table 1 (gaze IoU, agil vs tgaze) and Table 2 (accuracy + t-test)."""

from __future__ import annotations

from pathlib import Path

from gazebench.tasks import ablate


def test_tiny_tagil_ablation_writes_both_tables(tiny_cfg):
    cfg = tiny_cfg(
        ["ablation=tagil", "ablation.seeds=2", "overrides=['debug=tiny']"],
        sub="ab",
        config_name="ablate",
    )
    ablate.validate(cfg)
    result = ablate.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    assert (
        result["runs"] == 2 * 2 + 3 * 2
    )  # gaze study (agil, tgaze) then bc/agil/tagil, 2 seeds each
    table1 = (run_dir / "ablation_gaze.md").read_text()
    assert "agil" in table1 and "tgaze" in table1 and "iou" in table1
    table2 = (run_dir / "ablation.md").read_text()
    assert "tagil" in table2 and "accuracy" in table2 and "Welch t-test" in table2
    tests = result["studies"]["main"]["tests"]
    assert len(tests) == 1 and tests[0]["n_a"] == 2 and tests[0]["n_b"] == 2
    # agil/tagil cells used the same seed's T-Gaze run as their gaze net
    main_rows = (run_dir / "runs.csv").read_text().splitlines()
    assert len(main_rows) == 1 + 6
    overrides = (run_dir / "8" / ".hydra" / "overrides.yaml").read_text()
    assert "gaze.checkpoint=" in overrides and str(run_dir / "2") in overrides
