"""PPO: a tiny run's outputs, atomic checkpoints, exact resume (in-process and after SIGKILL)."""

from __future__ import annotations

import functools
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from omegaconf import open_dict

from gazebench.runtime import checkpoint as ckpt_mod
from gazebench.runtime.checkpoint import load_checkpoint, save_checkpoint
from gazebench.runtime.errors import CheckpointWriteError, ConfigError
from gazebench.runtime.metrics_log import read_metrics
from gazebench.tasks import train_ppo


def _weights(run_dir: Path) -> dict[str, torch.Tensor]:
    return load_checkpoint(run_dir / "checkpoints" / "latest.pt")["model"]


def _assert_same_weights(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_tiny_run_writes_summary_metrics_and_two_checkpoints(tiny_cfg):
    cfg = tiny_cfg()
    metrics = train_ppo.run(cfg)
    run_dir = Path(cfg.paths.output_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["frames"] == 256 and summary["updates"] == 4
    assert summary["metrics"] == metrics
    from gazebench.runtime.provenance import git_commit

    assert summary["git_commit"] == git_commit() and len(summary["git_commit"] or "x" * 40) >= 40
    rows = read_metrics(run_dir / "metrics.jsonl")
    assert [r["step"] for r in rows] == [64, 128, 192, 256]
    for key in ("train/loss_policy", "train/loss_value", "train/entropy", "time/fps"):
        assert key in rows[-1]
    assert any("train/success_rate" in r for r in rows)  # 40-step episodes end inside 64 frames/env
    # The cost of the run and where it went, with the machine it ran on.
    split = summary["time_split"]
    assert summary["fps"] == pytest.approx(256 / summary["wall_s"])
    assert split["collect_s"] > 0 and split["update_s"] > 0
    assert split["collect_s"] + split["update_s"] + split["other_s"] == pytest.approx(
        summary["wall_s"]
    )
    assert summary["machine"]["cpu_model"] and summary["machine"]["cores"] >= 1
    assert summary["machine"]["torch_threads"] == 1  # debug=tiny sets train.threads=1
    png = run_dir / "learning_curve.png"
    assert summary["learning_curve"] == str(png) and png.stat().st_size > 1000
    ckpts = sorted(p.name for p in (run_dir / "checkpoints").glob("update_*.pt"))
    assert ckpts == ["update_000002.pt", "update_000004.pt"]
    assert (run_dir / "tb").is_dir() and any((run_dir / "tb").iterdir())


@pytest.mark.parametrize(
    "layout",
    [
        pytest.param([], id="in-process"),
        # one worker process, double-buffered (PipelinedCollector): spawn, so `make test-slow`
        pytest.param(["env.double_buffer=true"], id="double-buffered", marks=pytest.mark.slow),
    ],
)
def test_resume_matches_uninterrupted_run(tiny_cfg, layout):
    # The first part is a shorter run, extended on resume: a constant lr (a linear one anneals
    # over train.total_frames, and such an extension is refused: the test below).
    layout = ["algo.lr.kind=constant", *layout]
    full = tiny_cfg(layout, sub="full")
    train_ppo.run(full)
    full_dir = Path(full.paths.output_dir)
    first = tiny_cfg(["train.total_frames=128", *layout], sub="first")
    train_ppo.run(first)
    resumed = tiny_cfg([f"resume={first.paths.output_dir}", *layout], sub="resumed")
    metrics = train_ppo.run(resumed)
    _assert_same_weights(_weights(full_dir), _weights(Path(resumed.paths.output_dir)))
    assert _metrics_close(metrics, json.loads((full_dir / "summary.json").read_text())["metrics"])
    rows = read_metrics(Path(resumed.paths.output_dir) / "metrics.jsonl")
    assert [r["step"] for r in rows] == [64, 128, 192, 256]


def test_a_linear_lr_run_resumes_exactly_from_a_mid_run_checkpoint(tiny_cfg):
    """The default linear lr: a run resumed from its update-2 checkpoint, toward the same
    total, ends with the uninterrupted run's weights; extending it to another total is refused
    (the first part annealed toward the old one)."""
    full = tiny_cfg(["algo.lr.kind=linear"], sub="full")
    train_ppo.run(full)
    full_dir = Path(full.paths.output_dir)
    mid = full_dir / "checkpoints" / "update_000002.pt"
    resumed = tiny_cfg([f"resume={mid}", "algo.lr.kind=linear"], sub="resumed")
    train_ppo.run(resumed)
    _assert_same_weights(_weights(full_dir), _weights(Path(resumed.paths.output_dir)))
    rows = read_metrics(Path(resumed.paths.output_dir) / "metrics.jsonl")
    lrs = [r["train/lr"] for r in rows]
    assert lrs == sorted(lrs, reverse=True) and lrs[0] > lrs[-1] > 0
    longer = tiny_cfg(
        [f"resume={mid}", "algo.lr.kind=linear", "train.total_frames=512"], sub="longer"
    )
    with pytest.raises(ConfigError, match=r"train.total_frames=512: .* toward 256 on algo.lr"):
        train_ppo.validate(longer)  # the CLI's check, before anything is written
    assert not Path(longer.paths.output_dir).exists()
    with pytest.raises(ConfigError, match="train.total_frames=512"):
        train_ppo.run(longer)


def _metrics_close(a: dict, b: dict) -> bool:
    keys = [k for k in a if not k.startswith("time/")]
    return all(abs(a[k] - b[k]) < 1e-9 for k in keys) and set(keys) == {
        k for k in b if not k.startswith("time/")
    }


def test_resume_with_a_different_config_is_refused(tiny_cfg):
    first = tiny_cfg(["train.total_frames=64"], sub="first")
    train_ppo.run(first)
    other = tiny_cfg([f"resume={first.paths.output_dir}", "algo.clip_epsilon=0.3"], sub="other")
    with pytest.raises(ConfigError, match="algo.clip_epsilon"):
        train_ppo.run(other)


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "ck.pt"
    save_checkpoint(path, {"kind": "ppo", "x": torch.ones(3)})

    def torn_save(obj, f, *a, **k):
        f.write(b"half a checkpoint")
        raise OSError("disk full")

    monkeypatch.setattr(ckpt_mod.torch, "save", torn_save)
    with pytest.raises(CheckpointWriteError, match="ck.pt failed: disk full"):
        save_checkpoint(path, {"kind": "ppo", "x": torch.zeros(3)})
    monkeypatch.undo()
    assert torch.equal(load_checkpoint(path)["x"], torch.ones(3))
    assert [p.name for p in tmp_path.iterdir()] == ["ck.pt"]  # no temp file left behind


@pytest.mark.slow  # end-to-end, over 10 s: `make test-slow` (CI runs it)
def test_sigkill_then_resume_matches_uninterrupted(tmp_path):
    """A real process killed with SIGKILL mid-run, resumed from its last checkpoint."""
    exe = str(Path(sys.executable).parent / "gazebench")
    env = {**os.environ, "GAZEBENCH_RUNS_DIR": str(tmp_path / "runs")}
    common = ["debug=tiny", "train.total_frames=512", "train.checkpoint_every_updates=1"]
    ref = subprocess.run(
        [exe, "train-ppo", *common, "name=ref"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert ref.returncode == 0, ref.stderr
    ref_dir = Path(ref.stdout.strip().splitlines()[-1].removeprefix("run_dir="))

    proc = subprocess.Popen(
        [exe, "train-ppo", *common, "name=killed"],
        env=env,
        # not pipes: nobody reads them while the test polls, and a full one would stall the run
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    killed_dir = None
    deadline = time.time() + 240
    while time.time() < deadline:
        found = list(
            (tmp_path / "runs" / "train-ppo").glob("*_killed/checkpoints/update_000003.pt")
        )
        if found:
            killed_dir = found[0].parent.parent
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert killed_dir is not None, "the run never wrote its third checkpoint"
    assert not (killed_dir / "summary.json").exists()

    res = subprocess.run(
        [exe, "train-ppo", *common, "name=resumed", f"resume={killed_dir}"],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert res.returncode == 0, res.stderr
    res_dir = Path(res.stdout.strip().splitlines()[-1].removeprefix("run_dir="))
    _assert_same_weights(_weights(ref_dir), _weights(res_dir))
    ref_m = json.loads((ref_dir / "summary.json").read_text())["metrics"]
    res_m = json.loads((res_dir / "summary.json").read_text())["metrics"]
    assert _metrics_close(ref_m, res_m)


def test_precision_and_minibatch_errors(tiny_cfg):
    cfg = tiny_cfg(["algo.minibatch_size=4096"])
    with pytest.raises(ConfigError, match="algo.minibatch_size"):
        train_ppo.validate(cfg)
    cfg = tiny_cfg()
    with open_dict(cfg):
        cfg.train.precision = "fp8"
    with pytest.raises(ConfigError, match="train.precision"):
        train_ppo.validate(cfg)


def test_batchnorm_policy_starts_each_update_at_ratio_one():
    """Rollouts run in eval mode, updates in train mode with frozen normalisation statistics:
    a BatchNorm backbone gives the update the rollout's log-probs, so PPO's ratio starts at 1.
    In plain train mode a minibatch's own statistics would move it before any weight changed."""
    import functools

    from tensordict import TensorDict

    from gazebench.models.backbones import ResNetBackbone
    from gazebench.models.fusion import NoFusion
    from gazebench.models.policy import build_actor_critic

    torch.manual_seed(0)
    fusion = NoFusion(functools.partial(ResNetBackbone, arch="resnet18", weights=None), 64)
    ac = build_actor_critic(fusion, n_actions=5, hidden_sizes=[32])
    for m in ac.modules().modules():  # non-trivial running statistics, as after pretraining
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
    pixels = torch.randint(0, 256, (16, 64, 64, 3), dtype=torch.uint8)
    ac.rollout_mode()
    with torch.no_grad():
        action, old_logp, _ = ac.rollout.module(pixels)

    def ratio(mode):
        mode()
        mb = TensorDict({"pixels": pixels[:8], "action": action[:8]}, batch_size=[8])
        logits = ac.actor.module[0](ac.encoder(mb)["hidden"])
        logp = torch.distributions.Categorical(logits=logits).log_prob(action[:8])
        return (logp - old_logp[:8]).exp()

    assert (ratio(ac.update_mode) - 1).abs().max() < 1e-5
    # plain train mode: off by ~0.5% even with the near-uniform first policy (actor gain 0.01)
    assert (ratio(ac.modules().train) - 1).abs().max() > 1e-3
    assert ac.modules().training  # update mode is train mode but for the norm layers


@functools.cache
def _inductor_failure() -> str | None:
    """Why torch.compile cannot build a CPU kernel on this machine (no compiler, no Python
    headers, ...), tried once on a trivial function; None where it can."""
    try:
        torch.compile(lambda x: x * 2 + 1)(torch.ones(3))
    except Exception as e:  # an environment without a working toolchain, not our code
        return f"torch.compile cannot build CPU kernels here: {str(e).splitlines()[0][:200]}"
    return None


def _require_inductor() -> None:
    reason = _inductor_failure()
    if reason:
        pytest.skip(reason)


def test_compile_values_are_checked(tiny_cfg):
    cfg = tiny_cfg(["train.compile=maybe"])
    with pytest.raises(ConfigError, match=r"train.compile='maybe': must be true or false"):
        train_ppo.validate(cfg)
    cfg = tiny_cfg(["train.compile=true", "policy.memory=lstm", "policy.memory_size=16"])
    with pytest.raises(ConfigError, match=r"train.compile=true: feed-forward policies only"):
        train_ppo.validate(cfg)


def test_compile_without_a_cxx_compiler_is_a_clear_error(tiny_cfg, monkeypatch):
    monkeypatch.setattr(shutil, "which", lambda name: None)  # no compiler on PATH
    with pytest.raises(ConfigError, match=r"train.compile=true: .* needs a C\+\+ compiler"):
        train_ppo.validate(tiny_cfg(["train.compile=true"]))


@pytest.mark.slow  # torch.compile: seconds of inductor codegen
@pytest.mark.parametrize("fusion", ["none", "weighted"])
def test_compiled_minibatch_loss_and_gradients_equal_eager(tiny_cfg, fusion):
    from tensordict import TensorDict

    _require_inductor()
    from gazebench.algos import ppo
    from gazebench.models.factory import make_actor_critic

    over = ["fusion=weighted", "gaze=saliency"] if fusion == "weighted" else []
    cfg = tiny_cfg(over)
    torch.manual_seed(0)
    ac = make_actor_critic(cfg, 8)
    res, mb = int(cfg.env.resolution), 32
    inp = {"pixels": torch.randint(0, 256, (mb, res, res, 3), dtype=torch.uint8)}
    if fusion == "weighted":
        inp["gaze"] = torch.randint(0, 256, (mb, 1, res, res), dtype=torch.uint8)
    with torch.no_grad():
        sample = ac.policy(TensorDict(inp, [mb])).exclude("hidden", "logits")
    sample["action_log_prob"] = sample["action_log_prob"] + 0.1 * torch.randn(mb)  # ratios != 1
    sample["advantage"], sample["value_target"] = torch.randn(mb, 1), torch.randn(mb, 1)
    loss_module = ppo.make_loss(ac, cfg.algo)
    ac.update_mode()
    params = [p for p in ac.parameters() if p.requires_grad]

    def grads(fn):
        loss, terms = fn(sample.clone())
        g = torch.autograd.grad(loss, params)
        return loss.detach(), {k: v.detach() for k, v in terms.items()}, g

    eager = grads(lambda td: ppo.minibatch_loss(loss_module, ac, td, True))
    compiled = grads(ppo.compiled_minibatch_loss(loss_module, ac, True))
    torch.testing.assert_close(compiled[0], eager[0], rtol=1e-5, atol=1e-6)
    for k in eager[1]:
        torch.testing.assert_close(compiled[1][k], eager[1][k], rtol=1e-5, atol=1e-6)
    for a, b in zip(compiled[2], eager[2], strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)
    assert any(float(g.abs().max()) > 0 for g in eager[2])


@pytest.mark.slow  # torch.compile in three tiny runs
def test_a_compiled_run_repeats_itself_and_resumes_exactly(tiny_cfg):
    _require_inductor()
    over = ["train.compile=true"]
    a = tiny_cfg(over, sub="a")
    train_ppo.run(a)
    b = tiny_cfg(over, sub="b")
    train_ppo.run(b)
    _assert_same_weights(_weights(Path(a.paths.output_dir)), _weights(Path(b.paths.output_dir)))
    mid = Path(a.paths.output_dir) / "checkpoints" / "update_000002.pt"
    resumed = tiny_cfg([f"resume={mid}", *over], sub="resumed")
    train_ppo.run(resumed)
    _assert_same_weights(
        _weights(Path(a.paths.output_dir)), _weights(Path(resumed.paths.output_dir))
    )
