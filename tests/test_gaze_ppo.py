"""Gaze in PPO: sources, the gaze reward, train/eval with fusion, and the bad-input cases."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from gazebench.gaze.models import AGILGazeNet, FastHeatmap, to_checkpoint
from gazebench.gaze.provider import GazeSource, GazeTransform, gaze_iou
from gazebench.runtime.errors import CheckpointError, ConfigError
from gazebench.tasks import ablate, evaluate, train_ppo


class FixedGaze(GazeSource):
    def __init__(self, heat: torch.Tensor):
        self.heat = heat

    def __call__(self, pixels, extras=None):
        return self.heat.expand(pixels.shape[0], *self.heat.shape[-2:])


def _gaze_file(tmp_path: Path, model) -> Path:
    path = tmp_path / "gaze_run" / "gaze.pt"
    path.parent.mkdir(parents=True, exist_ok=True)
    torch.save(to_checkpoint(model), path)
    return path


def test_gaze_reward_is_scale_times_iou_on_non_success_steps():
    heat = torch.zeros(4, 4)
    heat[:2, :2] = 1.0  # gaze on the top-left 2x2 block
    mask = torch.zeros(2, 4, 4, dtype=torch.bool)
    mask[:, :2, :] = True  # target on the top two rows: IoU = 4 / 8
    td = TensorDict(
        {
            "pixels": torch.zeros(2, 4, 4, 3, dtype=torch.uint8),
            "target_mask": mask,
            "success": torch.tensor([False, True]),
            "reward": torch.tensor([[0.1], [0.1]]),
        },
        [2],
    )
    out = GazeTransform(FixedGaze(heat), reward_scale=2.0, threshold=0.3)._call(td)
    assert out["reward"][0].item() == pytest.approx(0.1 + 2.0 * 0.5)
    assert out["reward"][1].item() == pytest.approx(0.1)  # success steps get no gaze bonus
    assert out["gaze"].shape == (2, 1, 4, 4) and out["gaze"].dtype == torch.uint8
    assert out["gaze"][0, 0, 0, 0] == 255 and out["gaze"][0, 0, 3, 3] == 0
    assert gaze_iou(heat.expand(2, 4, 4), ~mask, 0.3).tolist() == pytest.approx([0.0, 0.0])


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_potential_gaze_shaping_is_a_difference_of_potentials_that_telescopes(gamma):
    """reward.gaze_shaping=potential: each step adds gamma * Φ(s') - Φ(s), Φ = scale * IoU and
    0 at success; so an episode that ends in success gets -Φ(s_0) in all (gamma 1), however
    long it kept the target in view."""
    from gazebench.gaze.provider import POTENTIAL_KEY

    heat = torch.zeros(4, 4)
    heat[:2, :2] = 1.0  # gaze on the top-left 2x2 block
    full, half = torch.zeros(1, 4, 4, dtype=torch.bool), torch.zeros(1, 4, 4, dtype=torch.bool)
    full[:, :2, :2] = True  # IoU 1
    half[:, :2, :] = True  # IoU 0.5
    t = GazeTransform(FixedGaze(heat), 2.0, 0.3, shaping="potential", gamma=gamma)

    def obs(mask, success=False):
        return TensorDict(
            {
                "pixels": torch.zeros(1, 4, 4, 3, dtype=torch.uint8),
                "target_mask": mask,
                "success": torch.tensor([success]),
                "reward": torch.tensor([[0.1]]),
            },
            [1],
        )

    root = t._reset(TensorDict({}, [1]), obs(full).exclude("reward", "success"))
    assert root[POTENTIAL_KEY].tolist() == [[2.0]]
    shaped = []
    for mask, success in ((half, False), (full, False), (half, True)):
        nxt = t._step(root, obs(mask, success))
        shaped.append(nxt["reward"].item() - 0.1)
        root = nxt.exclude("reward")
    expected = [gamma * 1.0 - 2.0, gamma * 2.0 - 1.0, 0.0 - 2.0]
    assert shaped == pytest.approx(expected)
    if gamma == 1.0:
        assert sum(shaped) == pytest.approx(-2.0)  # -Φ(s_0)
    # Φ is an observation of the potential form only; the dense (seed's) one is as before
    assert POTENTIAL_KEY in t.transform_observation_spec(_pixels_spec()).keys()
    dense = GazeTransform(FixedGaze(heat), 2.0, 0.3)
    assert POTENTIAL_KEY not in dense.transform_observation_spec(_pixels_spec()).keys()


def _pixels_spec():
    from torchrl.data import Bounded, Composite

    return Composite(
        pixels=Bounded(0, 255, shape=(1, 4, 4, 3), dtype=torch.uint8), shape=torch.Size([1])
    )


def test_a_run_trains_with_the_potential_gaze_reward(tiny_cfg):
    from gazebench.algos.ppo_env import make_ppo_env
    from gazebench.gaze.provider import POTENTIAL_KEY

    cfg = tiny_cfg(["gaze=saliency", "reward.gaze_scale=0.5", "reward.gaze_shaping=potential"])
    env = make_ppo_env(cfg, seed=0)
    assert POTENTIAL_KEY in env.observation_spec.keys()
    td = env.rollout(5, break_when_any_done=False)
    # Φ travels with every observation, root and next, shaped like the reward
    assert td[POTENTIAL_KEY].shape == td["next", POTENTIAL_KEY].shape == td["next", "reward"].shape
    kept = ~td["next", "done"][..., :-1, :]  # where no reset came between the two
    assert torch.equal(
        td[POTENTIAL_KEY][..., 1:, :][kept], td["next", POTENTIAL_KEY][..., :-1, :][kept]
    )
    env.close()
    metrics = train_ppo.run(cfg)
    assert (Path(cfg.paths.output_dir) / "summary.json").is_file() and metrics


def test_train_and_eval_with_weighted_fusion_and_learned_gaze(tiny_cfg, tmp_path):
    gaze_pt = _gaze_file(tmp_path, FastHeatmap(resolution=32))
    cfg = tiny_cfg(
        [
            "fusion=weighted",
            "gaze=learned",
            f"gaze.checkpoint={gaze_pt.parent}",
            "reward.gaze_scale=0.5",
        ]
    )
    train_ppo.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    ev = tiny_cfg(
        [f"checkpoint={run_dir}", "episodes=2", "video=true", "video_episodes=1", "device=auto"],
        sub="eval",
        config_name="eval",
    )
    metrics = evaluate.run(ev)
    assert 0.0 <= metrics["eval/gaze_iou"] <= 1.0
    out = json.loads((Path(ev.paths.output_dir) / "eval.json").read_text())
    assert all("gaze_iou" in e for e in out["episodes"]) and len(out["episodes"]) == 2
    assert (Path(ev.paths.output_dir) / "eval.mp4").stat().st_size > 1000


@pytest.mark.parametrize("fusion", ["channel", "bottleneck", "weighted"])
def test_fusion_without_gaze_is_refused(tiny_cfg, fusion):
    with pytest.raises(ConfigError, match="needs a gaze source"):
        train_ppo.validate(tiny_cfg([f"fusion={fusion}", "gaze=none"]))


@pytest.mark.parametrize(
    "overrides,expected",
    [
        ([], "none"),
        (["fusion=weighted"], "learned"),
        (["fusion=bottleneck"], "learned"),
        (["reward.gaze_scale=0.5"], "learned"),
        (["fusion=channel", "gaze=observer"], "observer"),
    ],
)
def test_default_gaze_source_follows_the_fusion(tiny_cfg, tmp_path, overrides, expected):
    from gazebench.gaze.provider import resolve_auto_source

    cfg = tiny_cfg(overrides)
    assert resolve_auto_source(cfg) == expected == cfg.gaze.source


def test_train_ppo_fusion_weighted_alone_uses_the_newest_gaze_run(tiny_cfg, tmp_path):
    cfg = tiny_cfg(["fusion=weighted"])
    with pytest.raises(ConfigError, match="gazebench train-gaze"):  # none yet: says what to run
        train_ppo.validate(cfg.copy())
    gaze_run = Path(cfg.paths.runs_dir) / "train-gaze" / "2026-01-01_00-00-00_fast_heatmap"
    gaze_run.mkdir(parents=True)
    torch.save(to_checkpoint(FastHeatmap(resolution=32)), gaze_run / "gaze.pt")
    train_ppo.validate(cfg)
    assert cfg.gaze.source == "learned"


def test_the_run_records_the_gaze_model_it_used_and_eval_reads_that_one(tiny_cfg, tmp_path):
    """gaze.checkpoint=auto is resolved once, into the run's config: a train-gaze run made
    after training does not change what eval fuses; and the gaze.pt is read once for the
    pre-flight check, validate and the env together."""
    from gazebench.gaze.models import _read_file
    from gazebench.runtime.hydra_entry import execute

    runs = None

    def gaze_run(name: str) -> Path:
        d = Path(runs) / "train-gaze" / name
        d.mkdir(parents=True)
        torch.save(to_checkpoint(FastHeatmap(resolution=32)), d / "gaze.pt")
        return d / "gaze.pt"

    cfg = tiny_cfg(["fusion=weighted", "reward.gaze_scale=0.5"])
    runs = cfg.paths.runs_dir
    first = gaze_run("2026-01-01_00-00-00_fast_heatmap")
    _read_file.cache_clear()
    execute(cfg, train_ppo.run, train_ppo.validate)  # as the CLI runs it, after its pre-flight
    assert _read_file.cache_info().misses == 1  # one read of gaze.pt for the whole run
    run_dir = Path(cfg.paths.output_dir)
    assert cfg.gaze.checkpoint == str(first.resolve())
    written = OmegaConf.load(run_dir / "config.yaml")
    assert written.gaze.source == "learned" and written.gaze.checkpoint == str(first.resolve())
    saved = torch.load(run_dir / "checkpoints" / "latest.pt", weights_only=False)
    assert saved["config"]["gaze"]["checkpoint"] == str(first.resolve())

    newer = gaze_run("2026-01-02_00-00-00_fast_heatmap")
    newer.touch()
    ev = tiny_cfg([f"checkpoint={run_dir}", "episodes=2"], sub="eval", config_name="eval")
    built = []
    real = evaluate.make_gaze_transform

    def spy(trained, seed, device="cpu"):
        t = real(trained, seed, device=device)
        built.append(t.source.path)
        return t

    evaluate.make_gaze_transform = spy
    try:
        evaluate.run(ev)
    finally:
        evaluate.make_gaze_transform = real
    assert built == [first.resolve()]


def test_act_samples_or_takes_the_most_likely_action_and_leaves_obs_alone(tiny_cfg):
    from gazebench.models.factory import make_actor_critic

    cfg = tiny_cfg(["fusion=weighted", "gaze=saliency"])
    ac = make_actor_critic(cfg, 5)
    ac.rollout_mode()
    obs = TensorDict(
        {
            "pixels": torch.randint(0, 256, (64, 32, 32, 3), dtype=torch.uint8),
            "gaze": torch.randint(0, 256, (64, 1, 32, 32), dtype=torch.uint8),
        },
        [64],
    )
    keys = set(obs.keys())
    logits = ac.actor.module[0](ac.encoder(obs.clone())["hidden"])
    assert torch.equal(ac.act(obs, greedy=True), logits.argmax(-1))
    torch.manual_seed(0)
    a = ac.act(obs)
    torch.manual_seed(0)
    assert torch.equal(a, ac.act(obs)) and set(obs.keys()) == keys
    torch.manual_seed(1)
    assert not torch.equal(a, ac.act(obs))  # sampled: 64 draws from ~uniform over 5 actions


def test_learned_gaze_of_the_wrong_kind_is_refused(tiny_cfg, tmp_path):
    atari = _gaze_file(tmp_path, AGILGazeNet())
    with pytest.raises(CheckpointError, match="atari"):
        train_ppo.validate(
            tiny_cfg(["fusion=weighted", "gaze=learned", f"gaze.checkpoint={atari}"])
        )
    ppo_run = tiny_cfg(["train.total_frames=64"], sub="ppo")
    train_ppo.run(ppo_run)
    with pytest.raises(CheckpointError, match="policy run dir"):
        train_ppo.validate(
            tiny_cfg(["gaze=learned", f"gaze.checkpoint={ppo_run.paths.output_dir}"], sub="x")
        )
    with pytest.raises(CheckpointError, match="'ppo' checkpoint"):
        ckpt = Path(ppo_run.paths.output_dir) / "checkpoints" / "latest.pt"
        train_ppo.validate(tiny_cfg(["gaze=learned", f"gaze.checkpoint={ckpt}"], sub="y"))


def test_heatmap_resolution_must_match_env(tiny_cfg, tmp_path):
    gaze_pt = _gaze_file(tmp_path, FastHeatmap(resolution=48))
    with pytest.raises(ConfigError, match="48x48.*env.resolution=32"):
        train_ppo.validate(
            tiny_cfg(["fusion=weighted", "gaze=learned", f"gaze.checkpoint={gaze_pt}"])
        )


def test_auto_checkpoint_without_a_gaze_run_names_the_command(tiny_cfg, tmp_path, monkeypatch):
    cfg = tiny_cfg(["fusion=weighted", "gaze=learned"])
    cfg.paths.runs_dir = str(tmp_path / "empty_runs")
    with pytest.raises(ConfigError, match="gazebench train-gaze"):
        train_ppo.validate(cfg)


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_tiny_ablation_writes_its_table(tiny_cfg):
    cfg = tiny_cfg(
        [
            "ablation=fusion",
            "ablation.seeds=2",
            "ablation.eval_episodes=0",
            "ablation.grid.fusion=[none,weighted]",
            "ablation.compare=[{factor: fusion, a: weighted, b: none}]",
            "overrides=['debug=tiny','gaze=saliency','train.total_frames=128']",
        ],
        sub="ablate",
        config_name="ablate",
    )
    ablate.validate(cfg)
    result = ablate.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    assert result["runs"] == 2 * 2 * 2
    table = (run_dir / "ablation.md").read_text()
    assert "success_rate" in table and "±" in table
    rows = (run_dir / "ablation.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 4  # header + fusion x gaze_scale cells
    assert (run_dir / "ablation.png").stat().st_size > 0
    assert OmegaConf.load(run_dir / "7" / ".hydra" / "config.yaml").seed == 1


def test_weighted_fusion_processor_stride_upsamples_smooth_weights():
    import functools

    from gazebench.models.backbones import NatureCNN
    from gazebench.models.fusion import WeightedFusion

    torch.manual_seed(0)
    full = WeightedFusion(functools.partial(NatureCNN), 32, processor_stride=1)
    pooled = WeightedFusion(functools.partial(NatureCNN), 32, processor_stride=4)
    pooled.load_state_dict(full.state_dict())
    yy, xx = torch.meshgrid(torch.arange(32.0), torch.arange(32.0), indexing="ij")
    gaze = torch.exp(-((yy - 12) ** 2 + (xx - 20) ** 2) / (2 * 6.0**2)).expand(2, 1, 32, 32)
    w_full, w_pooled = full.weights(gaze, (32, 32)), pooled.weights(gaze, (32, 32))
    assert w_pooled.shape == w_full.shape == (2, 3, 32, 32)
    assert (w_full - w_pooled).abs().max() < 0.05  # a blurred heatmap loses little at stride 4
    assert pooled(torch.rand(2, 3, 32, 32), gaze).shape == (2, 512)


@pytest.mark.parametrize(
    "override,message",
    [
        ("fusion.processor_stride=0", "fusion.processor_stride=0: must be an integer >= 1"),
        ("fusion.upsample=cubic", "fusion.upsample='cubic': must be one of nearest, bilinear"),
        ("fusion.processor_channels=[16]", "fusion.processor_channels=[16]: must be two integers"),
    ],
)
def test_bad_weighted_fusion_values_are_refused(tiny_cfg, override, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        train_ppo.validate(tiny_cfg(["fusion=weighted", "gaze=observer", override]))


def test_bottleneck_heads_must_divide_attn_dim(tiny_cfg):
    with pytest.raises(
        ConfigError, match="fusion.attn_dim=64: must be divisible by fusion.num_heads=3"
    ):
        train_ppo.validate(tiny_cfg(["fusion=bottleneck", "gaze=observer", "fusion.num_heads=3"]))


def test_complexity_preset_crosses_complexity_with_fusion(tiny_cfg):
    from gazebench.tasks import ablate

    cfg = tiny_cfg(["ablation=complexity"], sub="ablate", config_name="ablate")
    got = ablate.cells(cfg.ablation)
    assert got == [
        {"env.complexity": c, "fusion": f}
        for c in ("simple", "complex")
        for f in ("none", "weighted")
    ]
    assert cfg.ablation.seeds == 3 and "gaze=learned" in cfg.ablation.base
