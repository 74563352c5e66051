"""train-tagil: tiny BC / AGIL / TAGIL runs, TAGIL's weighted loss, exact resume, bad input,
and the ablation statistics."""

from __future__ import annotations

import json
import logging
import math
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf
from scipy import stats

from gazebench.algos import bc
from gazebench.algos.stats import mean_std_table, welch_ttest
from gazebench.gaze.models import AGILGazeNet, FastHeatmap, TGaze, to_checkpoint
from gazebench.models.bc_policy import GazePredictor, ImitationPolicy, gaze_mask
from gazebench.runtime.checkpoint import load_checkpoint
from gazebench.runtime.errors import CheckpointError, ConfigError, GazebenchError
from gazebench.runtime.hydra_entry import execute
from gazebench.runtime.metrics_log import read_metrics
from gazebench.tasks import train_tagil


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    """One cache dir (synthetic demonstrations + preprocessing) and gaze checkpoints for all."""
    d = tmp_path_factory.mktemp("tagil")
    torch.manual_seed(0)
    torch.save(to_checkpoint(TGaze(difficulty_grid=7)), d / "tgaze.pt")
    torch.save(to_checkpoint(AGILGazeNet(flow_channels=2, saliency_channels=1)), d / "agil.pt")
    torch.save(to_checkpoint(FastHeatmap()), d / "image.pt")
    return d


@pytest.fixture
def cfg_for(tiny_cfg, shared):
    def _make(overrides: list[str] | None = None, sub: str = "run"):
        return tiny_cfg(
            [f"dataset.cache_dir={shared / 'cache'}", "dataset.resolution=48", *(overrides or [])],
            sub=sub,
            config_name="train_tagil",
        )

    return _make


def _summary(cfg) -> dict:
    return json.loads((Path(cfg.paths.output_dir) / "summary.json").read_text())


# -- tiny runs --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("policy", "gaze"), [("bc", None), ("agil", "agil.pt"), ("tagil", "tgaze.pt")]
)
def test_tiny_run_of_each_policy(cfg_for, shared, policy, gaze):
    overrides = [f"imitation={policy}"]
    if gaze:
        overrides.append(f"gaze.checkpoint={shared / gaze}")
    if policy == "tagil":  # one short ALE rollout, through the T-Gaze flow + saliency path
        overrides += ["eval.rollouts=1", "eval.max_steps=8"]
    cfg = cfg_for(overrides)
    metrics = train_tagil.run(cfg)
    run_dir = Path(cfg.paths.output_dir)

    assert 0.0 <= metrics["eval/accuracy"] <= 1.0
    assert metrics["train/epochs"] == 2
    summary = _summary(cfg)
    assert summary["metrics"]["eval/accuracy"] == metrics["eval/accuracy"]
    assert summary["policy"] == policy
    # The split is by load_trial chain: trial 181 continues 150, so they stay together.
    data = summary["data"]
    train, val = set(data["train_trials"]), set(data["val_trials"])
    assert data["synthetic"] and train.isdisjoint(val) and train | val == {150, 181, 212}
    assert {150, 181} <= train or {150, 181} <= val
    rows = read_metrics(run_dir / "metrics.jsonl")
    assert [r["step"] for r in rows if "eval/accuracy" in r] == [1, 2]
    ckpt = load_checkpoint(run_dir, kind=train_tagil.CHECKPOINT_KIND)
    assert ckpt["bc_state"]["epoch"] == 2 and ckpt["policy"]["name"] == policy
    if policy == "tagil":
        assert metrics["eval/episode_length"] == 8 and "eval/score_mean" in metrics
        # the untrained T-Gaze's difficulty head decides every weight: all alpha or all 1
        assert metrics["train/mean_weight"] in (1.0, 2.0)
        assert "train/predicted_hard_fraction" in metrics
        assert ckpt["gaze_checkpoint"] == str(shared / gaze)
    else:
        assert metrics["train/mean_weight"] == 1.0


@pytest.mark.parametrize("monitor", ["accuracy", "loss"])
def test_early_stopping_keeps_the_best_epoch(cfg_for, monitor):
    # min_delta 100: no epoch can beat the first by that much, so patience 1 stops at epoch 2.
    cfg = cfg_for(["bc.epochs=10", "bc.patience=1", "bc.min_delta=100.0", f"bc.monitor={monitor}"])
    metrics = train_tagil.run(cfg)
    assert metrics["train/epochs"] == 2 and metrics["train/best_epoch"] == 1
    assert metrics["train/stopped_early"] == 1.0
    first = read_metrics(Path(cfg.paths.output_dir) / "metrics.jsonl")[0]
    assert metrics["eval/accuracy"] == first["eval/accuracy"]
    assert metrics["eval/loss"] == first["eval/loss"]
    summary = _summary(cfg)
    assert summary["stopped_epoch"] == 2 and summary["best_epoch"] == 1
    assert summary["early_stopping"]["monitor"] == f"eval/{monitor}"
    # policy.pt holds the best epoch's weights, not the last epoch's
    best = torch.load(summary["best_checkpoint"], weights_only=False)
    last = torch.load(
        Path(cfg.paths.output_dir) / "checkpoints" / "epoch_00002.pt", weights_only=False
    )
    assert best["epoch"] == 1
    for key, value in best["model"].items():
        assert torch.equal(value, last["bc_state"]["best_model"][key])
    assert any(not torch.equal(v, last["model"][k]) for k, v in best["model"].items())


def test_patience_null_trains_every_epoch_and_keeps_the_best(cfg_for):
    cfg = cfg_for(["bc.epochs=3", "bc.patience=null", "bc.min_delta=100.0"])
    metrics = train_tagil.run(cfg)
    summary = _summary(cfg)
    assert metrics["train/epochs"] == 3 and metrics["train/stopped_early"] == 0.0
    assert summary["stopped_epoch"] is None and summary["best_epoch"] == 1
    assert summary["early_stopping"]["patience"] is None


# -- the frozen gaze net's outputs, computed once a run ---------------------------------------
def test_gaze_table_is_the_same_run_faster(cfg_for, shared):
    # The table changes where the masks and P(hard) come from, not what they are: the same
    # run with bc.cache_gaze=false (the net run every batch) trains to the same metrics.
    base = ["imitation=tagil", f"gaze.checkpoint={shared / 'tgaze.pt'}", "bc.patience=null"]
    cached_cfg = cfg_for(base, sub="cached")
    plain_cfg = cfg_for([*base, "bc.cache_gaze=false"], sub="plain")
    cached, plain = train_tagil.run(cached_cfg), train_tagil.run(plain_cfg)
    for key in ("eval/accuracy", "eval/loss", "train/loss", "train/mean_weight"):
        assert cached[key] == pytest.approx(plain[key], rel=1e-5, abs=1e-7), key
    assert cached["eval/predicted_hard_fraction"] == plain["eval/predicted_hard_fraction"]
    record = _summary(cached_cfg)["gaze_cache"]
    data = _summary(cached_cfg)["data"]
    assert record["rows"] == data["train_rows"] + data["val_rows"] and record["build_s"] > 0
    assert _summary(plain_cfg)["gaze_cache"] is None


def test_gaze_table_holds_what_the_net_gives_and_skips_its_inputs(cfg_for, shared):
    cfg = cfg_for(["imitation=tagil", f"gaze.checkpoint={shared / 'tgaze.pt'}"])
    train_tagil.validate(cfg)
    gaze = train_tagil.load_gaze(cfg)
    demos, _ = train_tagil.load_demos(cfg)
    rows = demos.val_rows[:5]
    direct = demos.batch(rows, motion=True)
    expected = gaze(direct.frames, direct.flow, direct.saliency)
    demos.gaze_table = bc.precompute_gaze(gaze, demos, batch_size=7)
    cached = demos.batch(rows[::-1], motion=True)  # a batch sorts its rows
    assert cached.flow is None and cached.saliency is None  # not read: the net does not run
    assert torch.equal(cached.frames, direct.frames)
    torch.testing.assert_close(cached.gaze.mask, expected.mask, rtol=1e-5, atol=1e-7)
    torch.testing.assert_close(cached.gaze.p_hard, expected.p_hard, rtol=1e-5, atol=1e-7)
    with pytest.raises(KeyError, match="rows outside the table"):
        demos.gaze_table.lookup(np.array([len(demos.gaze_table.position)]))


def test_gaze_cache_auto_computes_per_batch_above_its_limit(cfg_for, shared, monkeypatch):
    monkeypatch.setattr(bc, "GAZE_CACHE_AUTO_BYTES", 1)
    cfg = cfg_for(["imitation=agil", f"gaze.checkpoint={shared / 'agil.pt'}", "bc.epochs=1"])
    train_tagil.run(cfg)
    assert _summary(cfg)["gaze_cache"] is None


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("bc.cache_gaze=sometimes", "bc.cache_gaze='sometimes': must be one of auto, true, false"),
        ("bc.patience=0", "bc.patience=0: must be an integer >= 1"),
        ("bc.patience=forty", "bc.patience='forty': must be an integer"),
        ("bc.monitor=f1", "bc.monitor='f1': must be one of loss, accuracy"),
    ],
)
def test_bad_early_stopping_values_name_the_field(cfg_for, override, needle):
    with pytest.raises(ConfigError, match=re.escape(needle)):
        train_tagil.validate(cfg_for([override]))


def test_early_stopping_on_loss_stops_when_the_loss_stops_falling(monkeypatch, tmp_path):
    # Keras' rule, as TAGIL's EarlyStopping(monitor="val_loss") applies it: lower is better.
    # Validation losses 2, 1, 3, 3 with accuracies that keep rising: patience 2 stops at
    # epoch 4 and keeps epoch 2, where monitoring accuracy would have kept epoch 4.
    from gazebench.runtime.metrics_log import MetricLogger

    scripted = iter([(2.0, 0.1), (1.0, 0.2), (3.0, 0.3), (3.0, 0.4)])

    def evaluate(*args, **kwargs):
        loss, accuracy = next(scripted)
        return {"eval/loss": loss, "eval/accuracy": accuracy}

    monkeypatch.setattr(bc, "evaluate", evaluate)
    monkeypatch.setattr(
        bc, "train_epoch", lambda *a, **k: {"train/loss": 0.0, "train/accuracy": 0.0}
    )
    node = OmegaConf.create(
        {
            "epochs": 10,
            "batch_size": 4,
            "checkpoint_every_epochs": 100,
            "patience": 2,
            "min_delta": 0.0,
            "monitor": "loss",
        }
    )
    demos = SimpleNamespace(train_rows=np.arange(4), val_rows=np.arange(2))
    state = bc.BCState()
    logger = MetricLogger(tmp_path, tensorboard=False)
    policy = ImitationPolicy(4, 36, 18, False, False, 8, 0.0)
    best = bc.train(
        policy, None, demos, None, node, 1.0, logger, state, torch.Generator(), lambda s: None
    )
    logger.close()
    assert (state.epoch, state.best_epoch, state.stopped_early) == (4, 2, True)
    assert best["eval/loss"] == 1.0 and best["eval/accuracy"] == 0.2


# -- TAGIL's weighted cross-entropy -----------------------------------------------------------
def _tgaze_predicting(hard: bool) -> GazePredictor:
    net = TGaze(dropout=0.0)
    last = net.difficulty_head[-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.0, 8.0] if hard else [8.0, 0.0]))
    return GazePredictor(net)


def test_weighted_ce_weights_states_predicted_hard():
    logits = torch.tensor([[2.0, 0.0, -1.0], [0.5, 1.5, 0.0]])
    actions = torch.tensor([1, 1])
    ce = F.cross_entropy(logits, actions, reduction="none")
    # P(hard) 0.9 -> weight alpha = 2; 0.2 -> 1: mean(2 * ce0, ce1)
    loss, weights = bc.bc_loss(logits, actions, torch.tensor([[0.9], [0.2]]), 2.0)
    assert weights.tolist() == [2.0, 1.0]
    assert loss.item() == pytest.approx((2 * ce[0] + ce[1]).item() / 2)
    plain, ones = bc.bc_loss(logits, actions, None, 2.0)
    assert ones.tolist() == [1.0, 1.0] and plain.item() == pytest.approx(ce.mean().item())


def test_weights_come_from_the_tgaze_difficulty_head():
    torch.manual_seed(0)
    policy = ImitationPolicy(4, 48, 18, True, True, 32, 0.0)
    frames = torch.randint(0, 256, (3, 4, 48, 48), dtype=torch.uint8)
    flow, saliency = torch.randn(3, 2, 48, 48), torch.rand(3, 1, 48, 48)
    actions = torch.tensor([0, 3, 17])
    losses = {}
    for hard in (True, False):
        logits, p_hard = bc.forward(policy, _tgaze_predicting(hard), frames, flow, saliency)
        loss, weights = bc.bc_loss(logits, actions, p_hard, 2.0)
        assert weights.tolist() == ([2.0] * 3 if hard else [1.0] * 3)
        losses[hard] = (loss.item(), F.cross_entropy(logits, actions).item())
    assert losses[True][0] == pytest.approx(2 * losses[True][1])
    assert losses[False][0] == pytest.approx(losses[False][1])
    # TAGIL's policy reads P(hard): the two predictions give different logits
    assert losses[True][1] != pytest.approx(losses[False][1])


def test_gaze_stream_reads_frames_times_the_gaze_mask():
    log_probs = torch.log_softmax(torch.randn(2, 1 * 48 * 48), dim=1).view(2, 1, 48, 48)
    mask = gaze_mask(log_probs)
    assert mask.amax(dim=(1, 2, 3)).tolist() == pytest.approx([1.0, 1.0]) and mask.min() > 0
    torch.manual_seed(0)
    agil = ImitationPolicy(4, 48, 18, True, False, 32, 0.0)
    frames = torch.randint(0, 256, (2, 4, 48, 48), dtype=torch.uint8)
    assert not torch.allclose(agil(frames, mask), agil(frames, torch.ones_like(mask)))
    bc_net = ImitationPolicy(4, 48, 18, False, False, 32, 0.0)
    assert bc_net.gaze_tower is None and bc_net(frames).shape == (2, 18)


def test_policy_computes_the_agil_tagil_forward_in_any_memory_layout():
    # The policy runs its towers channels_last (oneDNN's faster layout); the numbers are the
    # plain NCHW forward's: AGIL's averaged streams, P(hard) after the flattened features.
    torch.manual_seed(0)
    net = ImitationPolicy(4, 48, 18, True, True, 32, 0.0)
    frames = torch.randint(0, 256, (3, 4, 48, 48), dtype=torch.uint8)
    mask, p_hard = torch.rand(3, 1, 48, 48), torch.rand(3, 1)
    x = frames.float() / 255.0
    features = 0.5 * (net.raw_tower(x) + net.gaze_tower(x * mask))
    expected = net.head(torch.cat([features.flatten(1), p_hard], dim=1))
    torch.testing.assert_close(net(frames, mask, p_hard), expected, rtol=1e-5, atol=1e-6)


# -- resume -----------------------------------------------------------------------------------
def test_resume_matches_uninterrupted_run(cfg_for):
    common = ["imitation.net.dropout=0.5"]  # dropout draws from the global RNG, which must resume
    full = cfg_for([*common, "bc.epochs=4"], sub="full")
    full_metrics = train_tagil.run(full)
    first = cfg_for([*common, "bc.epochs=2"], sub="first")
    train_tagil.run(first)
    resumed = cfg_for([*common, "bc.epochs=4", f"resume={first.paths.output_dir}"], sub="resumed")
    metrics = train_tagil.run(resumed)

    a = load_checkpoint(Path(full.paths.output_dir))
    b = load_checkpoint(Path(resumed.paths.output_dir))
    assert a["model"].keys() == b["model"].keys()
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    assert {k: v for k, v in metrics.items() if not k.startswith("time/")} == {
        k: v for k, v in full_metrics.items() if not k.startswith("time/")
    }
    rows = read_metrics(Path(resumed.paths.output_dir) / "metrics.jsonl")
    full_rows = read_metrics(Path(full.paths.output_dir) / "metrics.jsonl")
    assert [r["step"] for r in rows] == [1, 2, 3, 4]
    assert [r["train/loss"] for r in rows] == [r["train/loss"] for r in full_rows]


def test_a_run_from_before_the_imitation_group_resumes(cfg_for):
    """Runs made while the imitation nets were conf/policy/ recorded them as `policy`."""
    from gazebench.runtime.checkpoint import newest_checkpoint, save_checkpoint

    first = cfg_for(["bc.epochs=1"], sub="first")
    train_tagil.run(first)
    newest = newest_checkpoint(first.paths.output_dir)  # what resume=<run dir> reads
    state = load_checkpoint(newest)
    state["config"]["policy"] = state["config"].pop("imitation")
    save_checkpoint(newest, state)
    resumed = cfg_for(["bc.epochs=2", f"resume={first.paths.output_dir}"], sub="resumed")
    assert train_tagil.run(resumed)["train/epochs"] == 2


def test_resume_with_a_different_config_is_refused(cfg_for):
    first = cfg_for(["bc.epochs=1"], sub="first")
    train_tagil.run(first)
    other = cfg_for([f"resume={first.paths.output_dir}", "bc.batch_size=8"], sub="other")
    with pytest.raises(ConfigError, match="bc.batch_size"):
        train_tagil.run(other)


# -- bad input --------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("policy", "command"),
    [
        ("agil", "gazebench train-gaze gaze_model=agil dataset=atari_head"),
        ("tagil", "gazebench train-gaze gaze_model=tgaze dataset=atari_head"),
    ],
)
def test_gaze_policy_without_a_gaze_checkpoint_names_the_command(cfg_for, policy, command):
    with pytest.raises(ConfigError) as e:
        train_tagil.validate(cfg_for([f"imitation={policy}"]))
    assert f"imitation={policy} needs gaze.checkpoint=" in str(e.value) and command in str(e.value)


def test_tagil_refuses_a_gaze_net_without_difficulty_head(cfg_for, shared):
    with pytest.raises(CheckpointError, match="difficulty head.*gaze_model=tgaze"):
        train_tagil.validate(cfg_for(["imitation=tagil", f"gaze.checkpoint={shared / 'agil.pt'}"]))
    with pytest.raises(CheckpointError, match="gaze.checkpoint.*image"):
        train_tagil.validate(cfg_for(["imitation=agil", f"gaze.checkpoint={shared / 'image.pt'}"]))


def test_game_without_a_demonstrator_is_refused(cfg_for):
    with pytest.raises(ConfigError, match=r"dataset.game='Pong'.*Breakout, MsPacman"):
        train_tagil.validate(cfg_for(["dataset.game=Pong"]))


def test_missing_meta_data_csv_is_one_line(cfg_for, tmp_path):
    with pytest.raises(GazebenchError, match="meta_data.csv: file not found"):
        train_tagil.validate(cfg_for([f"dataset.root={tmp_path}"]))


def _synthetic_root(cfg) -> Path:
    from gazebench.gaze.data.atari_synth import synthetic_root

    d = cfg.dataset
    return synthetic_root(d.synth, int(d.synth.seed), d.cache_dir)


def test_wrong_label_header_exits_2_with_one_line(cfg_for, shared, tmp_path, capsys):
    root = tmp_path / "broken"
    shutil.copytree(_synthetic_root(cfg_for()), root)
    label = sorted((root / "breakout").glob("*.txt"))[0]
    lines = label.read_text().splitlines(keepends=True)
    label.write_text("frame,episode,score\n" + "".join(lines[1:]))
    cfg = cfg_for([f"dataset.root={root}", f"dataset.cache_dir={tmp_path / 'cache'}"])
    with pytest.raises(GazebenchError, match=label.name):
        train_tagil.run(cfg)
    with pytest.raises(SystemExit) as e:
        execute(cfg, train_tagil.run, train_tagil.validate)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and label.name in err and "header" in err


# -- one way to name the data ------------------------------------------------------------------
@pytest.mark.parametrize("spelling", ["breakout", "Breakout", "BREAKOUT"])
def test_the_dataset_group_names_the_data_and_the_game_is_spelled_once(cfg_for, spelling):
    cfg = cfg_for([f"dataset.game={spelling}"])
    train_tagil.validate(cfg)
    assert cfg.dataset.game == "Breakout" and cfg.dataset.synth.game == "Breakout"


def test_deprecated_demos_keys_still_work_and_say_so(cfg_for, caplog, monkeypatch):
    monkeypatch.setattr(train_tagil, "_DEPRECATIONS_SAID", set())
    cfg = cfg_for(["demos.game=breakout", "demos.synthetic.frames=30", "demos.split_seed=3"])
    with caplog.at_level(logging.WARNING, logger="gazebench.tasks.train_tagil"):
        train_tagil.validate(cfg)
    assert cfg.dataset.game == "Breakout" and cfg.dataset.synth.frames == 30
    assert cfg.dataset.split_seed == 3
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    deprecations = [w for w in warnings if "deprecated" in w]
    assert len(deprecations) == 1 and "\n" not in deprecations[0]
    assert "demos.game -> dataset.game" in deprecations[0]
    assert "demos.synthetic.frames -> dataset.synth.frames" in deprecations[0]
    # the CLI validates a config twice (precheck, then run): still one line
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="gazebench.tasks.train_tagil"):
        train_tagil.validate(
            cfg_for(["demos.game=breakout", "demos.synthetic.frames=30", "demos.split_seed=3"])
        )
    assert not [r for r in caplog.records if "deprecated" in r.getMessage()]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["train-tagil", "dataset.game=Pongg"], "dataset.game='Pongg': unknown Atari game"),
        (["train-gaze", "gaze_model=agil", "dataset=atari_head", "dataset.game=pongg"], "'pongg'"),
        (
            ["train-gaze", "gaze_model=tgaze", "dataset=atari_head", "smote=smite"],
            "smote='smite': must be one of none, feature, temporal",
        ),
        (["train-tagil", "bc.monitor=f1"], "bc.monitor='f1': must be one of loss, accuracy"),
    ],
)
def test_bad_data_names_exit_2_with_one_line(argv, needle, capsys, runs_dir):
    from gazebench import cli

    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err
    assert not runs_dir.exists() or not any(runs_dir.rglob(".hydra"))


# -- ablation statistics ----------------------------------------------------------------------
def test_welch_ttest_matches_a_hand_computed_example():
    a, b = [1.0, 2.0, 3.0, 4.0], [3.0, 5.0, 7.0]
    # means 2.5, 5; sample variances 5/3, 4; se^2 = 5/12 + 4/3 = 1.75
    t_hand = -2.5 / math.sqrt(1.75)
    df_hand = 1.75**2 / ((5 / 12) ** 2 / 3 + (4 / 3) ** 2 / 2)  # Welch-Satterthwaite: 3.2347
    t, p = welch_ttest(a, b)
    assert t == pytest.approx(t_hand) and t == pytest.approx(-1.889822, abs=1e-6)
    assert p == pytest.approx(2 * stats.t.sf(abs(t_hand), df_hand))
    assert p == pytest.approx(0.148471, abs=1e-6)
    with pytest.raises(ValueError):
        welch_ttest([1.0], b)


def test_mean_std_table_groups_in_order_of_appearance():
    rows = [
        {"game": "breakout", "policy": "tagil", "seed": 0, "eval/accuracy": 0.5},
        {"game": "breakout", "policy": "agil", "seed": 0, "eval/accuracy": 0.4},
        {"game": "breakout", "policy": "tagil", "seed": 1, "eval/accuracy": 0.7},
        {"game": "breakout", "policy": "tagil", "seed": 2, "eval/accuracy": 0.6},
        {"game": "breakout", "policy": "agil", "seed": 1, "eval/accuracy": None},
    ]
    table = mean_std_table(rows, ["game", "policy"], "eval/accuracy")
    assert [(r["game"], r["policy"], r["n"]) for r in table] == [
        ("breakout", "tagil", 3),
        ("breakout", "agil", 1),
    ]
    assert table[0]["mean"] == pytest.approx(0.6)
    assert table[0]["std"] == pytest.approx(0.1)  # sqrt((0.01 + 0.01 + 0) / 2)
    assert table[1]["mean"] == pytest.approx(0.4) and math.isnan(table[1]["std"])
    assert table[0]["metric"] == "eval/accuracy"


# -- benchmark --------------------------------------------------------------------------------
def test_bench_tagil_reports_samples_per_second():
    params = OmegaConf.create(
        {
            "policy": "tagil",
            "batch_size": 16,
            "resolution": 48,
            "frames": 32,
            "seconds": 0.1,
        }
    )
    params.threads, params.seed = 1, 0
    rate = bc.bench_tagil(params)
    assert np.isfinite(rate) and rate > 0
    with pytest.raises(ConfigError, match="missing seed"):
        bc.bench_tagil({k: v for k, v in params.items() if k != "seed"})


# -- game-score rollouts ----------------------------------------------------------------------
class ScriptedAtari:
    """Stands in for make_atari_env's env: episode k lasts lengths[k] decisions, and each
    decision scores its action id, so the score shows which actions the policy took."""

    def __init__(self, lengths: list[int], frame_stack: int, resolution: int) -> None:
        self.lengths, self.k, self.t = lengths, -1, 0
        self.shape = (frame_stack, resolution, resolution)
        self.rng = np.random.default_rng(0)
        self.seeds: list[int | None] = []
        self.seen: list[tuple[np.ndarray, int]] = []  # (observation, action) per decision
        self.closed = False
        screen = lambda: self.rng.integers(0, 256, (210, 160, 3), dtype=np.uint8)  # noqa: E731
        self.unwrapped = SimpleNamespace(ale=SimpleNamespace(getScreenRGB=screen))

    def _obs(self) -> np.ndarray:
        self.obs = self.rng.integers(0, 256, self.shape, dtype=np.uint8)
        return self.obs

    def reset(self, seed: int | None = None):
        self.k, self.t = self.k + 1, 0
        self.seeds.append(seed)
        return self._obs(), {}

    def step(self, action: int):
        self.seen.append((self.obs, int(action)))
        self.t += 1
        return self._obs(), float(action), self.t >= self.lengths[self.k], False, {}

    def close(self) -> None:
        self.closed = True


def test_rollouts_score_what_the_cloned_policy_does():
    torch.manual_seed(0)
    policy = ImitationPolicy(4, 36, 18, False, False, 16, 0.0)
    env = ScriptedAtari([3, 7, 2], frame_stack=4, resolution=36)
    made = {}

    def make_env(game, **kwargs):
        made.update(game=game, **kwargs)
        return env

    node = OmegaConf.create(
        {"max_steps": 5, "frameskip": 4, "repeat_action_probability": 0.25, "policy_mode": "greedy"}
    )
    scores = bc.rollout_scores(
        policy, None, "Breakout", 3, node, 36, 4, "dxdy", seed=10, make_env=make_env
    )
    # every decision is the policy's greedy action on the observation it was shown
    with torch.no_grad():
        for obs, action in env.seen:
            assert action == int(policy(torch.from_numpy(obs)[None]).argmax())
    # episodes of 3, 7 (cut at max_steps 5) and 2 decisions; score = sum of the actions
    actions = [a for _, a in env.seen]
    per_episode = [sum(actions[:3]), sum(actions[3:8]), sum(actions[8:10])]
    assert len(actions) == 10 and scores["eval/episode_length"] == pytest.approx(10 / 3)
    assert scores["eval/score_mean"] == pytest.approx(np.mean(per_episode))
    assert scores["eval/score_std"] == pytest.approx(np.std(per_episode))
    assert scores["eval/episodes"] == 3 and env.seeds == [10, 11, 12] and env.closed
    assert made["game"] == "Breakout" and made["full_action_space"] is True
    assert made["frameskip"] == 4 and made["repeat_action_probability"] == 0.25


def test_rollouts_of_a_tgaze_policy_feed_it_flow_and_saliency():
    calls = []

    class Spy(GazePredictor):
        def __call__(self, frames, flow=None, saliency=None):
            calls.append((tuple(flow.shape), tuple(saliency.shape)))
            return super().__call__(frames, flow, saliency)

    torch.manual_seed(0)
    gaze = Spy(TGaze(difficulty_grid=7))
    policy = ImitationPolicy(4, 36, 18, True, True, 16, 0.0)
    env = ScriptedAtari([4, 4], frame_stack=4, resolution=36)
    node = OmegaConf.create(
        {
            "max_steps": 100,
            "frameskip": 4,
            "repeat_action_probability": 0.0,
            "policy_mode": "sample",
        }
    )
    scores = bc.rollout_scores(
        policy, gaze, "Breakout", 2, node, 36, 4, "dxdy", seed=0, make_env=lambda g, **k: env
    )
    assert scores["eval/episode_length"] == 4 and len(env.seen) == 8
    assert scores["eval/score_mean"] == pytest.approx(sum(a for _, a in env.seen) / 2)
    # Farneback (dx, dy) between the stack's last two frames, saliency of the colour screen
    assert calls == [((1, 2, 36, 36), (1, 1, 36, 36))] * 8


def test_rollouts_without_the_rom_stop_before_training_in_one_line(
    monkeypatch, tmp_path, capsys, runs_dir
):
    from gazebench import cli

    empty = tmp_path / "no_roms"
    empty.mkdir()
    monkeypatch.setenv("ALE_ROMS_DIR", str(empty))  # where ale-py looks for breakout.bin
    argv = ["train-tagil", "debug=tiny", "eval.rollouts=2"]
    try:
        code = cli.main(argv)
    except SystemExit as e:
        code = int(e.code)
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "eval.rollouts=2: ALE cannot load the ROM of Breakout" in err and "breakout.bin" in err
    assert not runs_dir.exists() or not any(runs_dir.rglob("metrics.jsonl"))


def test_the_table2_script_tables_the_seeds_every_policy_finished(tmp_path):
    from conftest import load_script

    script = load_script("tagil_table2_tests")
    k = 0
    for policy, base in (("bc", 0.5), ("agil", 0.7), ("tagil", 0.72)):
        for seed in range(3 if policy != "tagil" else 2):
            run = tmp_path / str(k)
            run.mkdir()
            k += 1
            (run / "ablate_job.json").write_text(json.dumps({"study": "main", "seed": seed}))
            metrics = {
                "eval/accuracy": base + 0.01 * seed,
                "eval/accuracy_hard": base,
                "eval/score_mean": 10 * base + seed,
            }
            summary = {"policy": policy, "epochs": 100 + seed, "metrics": metrics}
            (run / "summary.json").write_text(json.dumps(summary))
    by_policy = script.table2_rows(tmp_path)
    assert [r["seed"] for r in sorted(by_policy["bc"], key=lambda r: r["seed"])] == [0, 1]
    lines = script.report(by_policy)
    assert lines[0] == "complete seeds [0, 1]"
    assert lines[1].startswith("bc, acc 0.505 ± 0.007") and "epochs 100-101" in lines[1]
    assert any(line.startswith("agil vs bc acc: t = ") for line in lines)


def test_the_table2_script_pools_a_lost_ablations_runs_csv_per_metric(tmp_path):
    from conftest import load_script

    script = load_script("tagil_table2_tests")
    runs = tmp_path / "dir"
    for k, (seed, policy) in enumerate((s, p) for s in (2, 3) for p in ("bc", "agil", "tagil")):
        (runs / str(k)).mkdir(parents=True)
        job = {"study": "main", "seed": seed}
        (runs / str(k) / "ablate_job.json").write_text(json.dumps(job))
        base = {"bc": 0.5, "agil": 0.7, "tagil": 0.72}[policy]
        metrics = {
            "eval/accuracy": base,
            "eval/accuracy_hard": base + 0.1 * (seed - 1),
            "eval/score_mean": 1.0 + seed,
        }
        summary = {"policy": policy, "epochs": 118 + seed, "metrics": metrics}
        (runs / str(k) / "summary.json").write_text(json.dumps(summary))
    lost = tmp_path / "runs.csv"
    lines = ["job,seed,imitation,accuracy,score,run_dir"]
    lines += [
        f"{j},{s},{p},{0.5 + 0.1 * s},{2 + s},/gone/{j}"
        for j, (s, p) in enumerate((s, p) for s in (0, 1) for p in ("bc", "agil", "tagil"))
    ]
    lost.write_text("\n".join(lines) + "\n")
    by_policy = script.table2_rows([runs], [lost])
    assert sorted(r["seed"] for r in by_policy["agil"]) == [0, 1, 2, 3]
    out = script.report(by_policy)
    assert out[0] == "complete seeds [0, 1, 2, 3]"
    # bc: accuracy over 4 runs (0.5, 0.6, 0.5, 0.5); hard-state accuracy and epochs only from
    # the 2 run dirs (0.6, 0.7)
    assert out[1].startswith("bc, acc 0.525 ± 0.050, hard 0.650 ± 0.071 (n = 2), score ")
    assert out[1].endswith("epochs 120-121 (n = 2)")
    assert out[4].startswith("tagil vs agil acc: t = ") and out[4].endswith("(n = 4, 4)")
    assert out[5].startswith("tagil vs agil hard: t = ") and out[5].endswith("(n = 2, 2)")
    with pytest.raises(SystemExit, match="policy bc seed 2 is given twice"):
        script.table2_rows([runs, runs])


def test_the_table2_scripts_hard_state_pooling_from_rounded_moments_is_exact(tmp_path):
    """Hard-state accuracies are k/26: the 3-decimal mean ± std of 8 runs give back their
    integer sums, and pooled with 2 more runs the mean, std and Welch test equal those of all
    10 values."""
    from conftest import load_script

    from gazebench.algos.stats import welch_ttest

    script = load_script("tagil_table2_tests")
    rng = np.random.default_rng(3)
    k = {p: rng.integers(lo, lo + 4, 10) for p, lo in (("bc", 17), ("agil", 21), ("tagil", 22))}
    lines = ["complete seeds [0, 1, 2, 3, 4, 5, 6, 7]"]
    for p, ks in k.items():
        v = ks[:8] / 26
        lines.append(f"{p}, acc 0.5 ± 0.1, hard {v.mean():.3f} ± {v.std(ddof=1):.3f}, score 1 ± 1")
    (tmp_path / "w.txt").write_text("\n".join(lines) + "\n")
    seeds, prior = script.read_hard(tmp_path / "w.txt", 26)
    assert seeds == list(range(8)) and int(prior["bc"].s) == int(k["bc"][:8].sum())
    assert int(prior["bc"].q) == int((k["bc"][:8] ** 2).sum())
    by_policy = {
        p: [{"seed": s, "hard": None if s < 8 else ks[s] / 26} for s in range(10)]
        for p, ks in k.items()
    }
    pooled = script.pooled_hard(by_policy, seeds, prior)
    full = {p: ks / 26 for p, ks in k.items()}
    for p in k:
        assert pooled[p].mean == pytest.approx(full[p].mean(), abs=1e-12)
        assert pooled[p].std == pytest.approx(full[p].std(ddof=1), abs=1e-12)
    t, pv = welch_ttest(full["tagil"], full["agil"])
    out = script.report_hard(pooled)
    assert out[3] == f"tagil vs agil hard: t = {t:.3f}, p = {pv:.2g} (n = 10, 10)"
    with pytest.raises(SystemExit, match="is no set of k/26"):
        script.Moments.from_rounded(8, 0.5, 0.001, 26)
    with pytest.raises(SystemExit, match=r"is 2 sets \(ambiguous\) of k/26"):  # wide: 14-26 of 26
        script.Moments.from_rounded(8, 0.663, 0.146, 26)
    with pytest.raises(SystemExit, match="the runs without hard-state accuracy are seeds"):
        script.pooled_hard(by_policy, [0, 1], prior)
