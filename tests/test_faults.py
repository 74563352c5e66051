"""Faults a long run meets (issue 11 §3): a NaN or Inf loss or gradient, and a checkpoint write
that fails (a full disk). Each stops the run with one clear line and exit 1, keeps the run dir,
and leaves the last good checkpoint loadable."""

from __future__ import annotations

import errno
import os

import pytest
import torch

from gazebench.runtime import checkpoint as ckpt_mod
from gazebench.runtime.checkpoint import load_checkpoint
from gazebench.runtime.errors import NonFiniteError
from gazebench.runtime.hydra_entry import execute
from gazebench.runtime.numerics import optimizer_step
from gazebench.tasks import train_ppo


def _net():
    torch.manual_seed(0)
    net = torch.nn.Linear(3, 1)
    return net, torch.optim.SGD(net.parameters(), lr=0.1)


def test_a_finite_step_changes_the_weights_and_returns_the_loss():
    net, opt = _net()
    before = net.weight.detach().clone()
    loss = net(torch.ones(4, 3)).pow(2).mean()
    assert optimizer_step(opt, loss, net.parameters(), "batch 1") == pytest.approx(loss.item())
    assert not torch.equal(before, net.weight)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_non_finite_loss_stops_before_the_weights_change_and_names_the_term(bad):
    net, opt = _net()
    before = net.weight.detach().clone()
    value = net(torch.ones(4, 3)).mean() * 0 + bad
    loss = net(torch.ones(4, 3)).mean() + value
    with pytest.raises(NonFiniteError, match=r"update 3, epoch 1: the loss is .*value="):
        optimizer_step(
            opt, loss, net.parameters(), "update 3, epoch 1", {"policy": 0.1, "value": value}
        )
    assert torch.equal(before, net.weight)


def test_a_non_finite_gradient_stops_before_the_weights_change():
    net, opt = _net()
    before = net.weight.detach().clone()
    x = net(torch.ones(4, 3)).mean() * 0  # finite loss 0, but d sqrt(x)/dx at 0 is inf
    with pytest.raises(NonFiniteError, match="gradient norm is"):
        optimizer_step(opt, x.sqrt(), net.parameters(), "epoch 2, batch 1", max_grad_norm=0.5)
    assert torch.equal(before, net.weight)


def _tiny_ppo(tiny_cfg):
    return tiny_cfg(["train.total_frames=256", "train.checkpoint_every_updates=1"])


def _stops(cfg, capsys):
    with pytest.raises(SystemExit) as e:
        execute(cfg, train_ppo.run, train_ppo.validate)
    assert e.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err)
    return err


def test_a_nan_in_ppo_keeps_the_last_good_checkpoint(tiny_cfg, monkeypatch, capsys):
    from gazebench.algos import ppo

    cfg = _tiny_ppo(tiny_cfg)
    real, calls = ppo.minibatch_loss, {"n": 0}
    per_update = int(cfg.algo.epochs) * -(
        -int(cfg.env.num_envs) * int(cfg.algo.rollout_steps) // int(cfg.algo.minibatch_size)
    )

    def poisoned(*args, **kwargs):  # the second update's first minibatch: value loss NaN
        loss, terms = real(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] == per_update + 1:
            terms = {**terms, "value": torch.tensor(float("nan"))}
            loss = loss + terms["value"]
        return loss, terms

    monkeypatch.setattr(ppo, "minibatch_loss", poisoned)
    err = _stops(cfg, capsys)
    assert err[0].startswith("gazebench: stopped: update 2, epoch 1, minibatch 1: the loss is nan")
    assert "value=nan" in err[0]
    run_dir = cfg.paths.output_dir
    assert f"run_dir={run_dir} is kept" in err[1]
    state = load_checkpoint(run_dir)  # latest.pt: update 1, the last good one
    assert state["ppo_state"]["update"] == 1
    for t in state["model"].values():
        assert torch.isfinite(t).all()


def test_a_full_disk_stops_cleanly_and_leaves_the_previous_checkpoint(
    tiny_cfg, monkeypatch, capsys
):
    cfg = _tiny_ppo(tiny_cfg)
    real, calls = torch.save, {"n": 0}

    def full_disk(obj, f, *args, **kwargs):  # the second checkpoint hits ENOSPC mid-write
        calls["n"] += 1
        if calls["n"] == 2:
            f.write(b"partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(obj, f, *args, **kwargs)

    monkeypatch.setattr(ckpt_mod.torch, "save", full_disk)
    err = _stops(cfg, capsys)
    assert "No space left on device" in err[0] and "update_000002.pt" in err[0]
    run_dir = cfg.paths.output_dir
    ckpts = sorted(p.name for p in (ckpt_mod.Path(run_dir) / "checkpoints").iterdir())
    assert ckpts == ["latest.pt", "update_000001.pt"], ckpts  # no temp file left behind
    monkeypatch.setattr(ckpt_mod.torch, "save", real)
    assert load_checkpoint(run_dir)["kind"] == "ppo"


def test_a_kill_between_a_checkpoint_and_latest_resumes_from_the_checkpoint(tmp_path):
    """The numbered file is renamed into place first and latest.pt pointed at it after: a
    SIGKILL in between (the R1 stress test found one) leaves latest.pt on the checkpoint before,
    or missing for a run's first one. Resuming the run dir takes the newest numbered file."""
    saver = ckpt_mod.Checkpointer(tmp_path, "epoch_{:03d}.pt", keep=3)
    first = tmp_path / "checkpoints" / "epoch_001.pt"
    ckpt_mod.save_checkpoint(first, {"kind": "gaze", "epoch": 1})  # killed before point_latest
    assert not (tmp_path / "checkpoints" / "latest.pt").exists()
    assert load_checkpoint(tmp_path, field="resume")["epoch"] == 1
    saver.save(2, {"kind": "gaze", "epoch": 2})
    third = tmp_path / "checkpoints" / "epoch_003.pt"
    ckpt_mod.save_checkpoint(third, {"kind": "gaze", "epoch": 3})
    assert load_checkpoint(tmp_path / "checkpoints" / "latest.pt")["epoch"] == 2  # one behind
    assert load_checkpoint(tmp_path, field="resume")["epoch"] == 3
    (tmp_path / "empty").mkdir()
    with pytest.raises(ckpt_mod.CheckpointError, match="empty: run dir has no checkpoints/latest"):
        load_checkpoint(tmp_path / "empty", field="resume")


def test_pruning_and_resume_order_checkpoints_by_number_not_by_name(tmp_path):
    """`epoch_{:03d}` outgrows its width at epoch 1000; `epoch_1000.pt` sorts before
    `epoch_999.pt` as text, and must neither be pruned first nor lose to it on resume."""
    saver = ckpt_mod.Checkpointer(tmp_path, "epoch_{:03d}.pt", keep=2)
    for epoch in (998, 999, 1000, 1001):
        saver.save(epoch, {"kind": "gaze", "epoch": epoch})
    left = sorted(p.name for p in (tmp_path / "checkpoints").glob("epoch_*.pt"))
    assert left == ["epoch_1000.pt", "epoch_1001.pt"]
    assert load_checkpoint(tmp_path, field="resume")["epoch"] == 1001


class _Payload:
    """What a malicious checkpoint carries: unpickling it would run a command."""

    def __reduce__(self):
        return (os.system, ("touch " + str(_Payload.marker),))


def test_a_pickled_object_is_refused_without_running_it(tmp_path, capsys, runs_dir):
    from gazebench import cli

    _Payload.marker = tmp_path / "pwned"
    bad = tmp_path / "evil.pt"
    torch.save({"kind": "ppo", "model": {}, "x": _Payload()}, bad)
    assert cli.main(["eval", f"checkpoint={bad}"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert "holds pickled objects that gazebench does not load (posix.system)" in err
    assert not _Payload.marker.exists()


def test_every_state_a_trainer_saves_loads_weights_only(tiny_cfg):
    """A fresh PPO run's checkpoint (counters, env state, RNG) loads with weights_only=True."""
    cfg = tiny_cfg(["train.total_frames=128"])
    train_ppo.run(cfg)
    state = load_checkpoint(cfg.paths.output_dir, kind="ppo")
    assert state["ppo_state"]["frames"] == 128 and isinstance(state["ppo_state"]["episodes"], list)
    from gazebench.algos.ppo import PPOState

    restored = PPOState.from_checkpoint(state["ppo_state"])
    assert (
        restored.episodes.maxlen == 100
        and list(restored.episodes) == state["ppo_state"]["episodes"]
    )


@pytest.mark.slow  # a fresh interpreter
def test_a_fresh_process_evaluates_a_checkpoint(tiny_cfg, tmp_path):
    """Weights-only loading must not depend on what a process happens to have imported: eval
    in a new process loads a train-ppo checkpoint (env state, counters) before building any
    env. `make demo` caught this once; this keeps it caught."""
    import subprocess
    import sys

    from gazebench.runtime.checkpoint import CHECKPOINT_DIR, LATEST

    cfg = tiny_cfg(["train.total_frames=128"])
    train_ppo.run(cfg)
    code = (
        "import sys\n"
        "from gazebench.runtime.checkpoint import load_checkpoint\n"
        "s = load_checkpoint(sys.argv[1], kind='ppo'); print(s['ppo_state']['frames'])\n"
    )
    path = f"{cfg.paths.output_dir}/{CHECKPOINT_DIR}/{LATEST}"
    out = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "128", out.stderr[-2000:]


@pytest.mark.slow  # env worker processes (spawn), two short runs
@pytest.mark.parametrize(
    "policy",
    [
        ["env.double_buffer=true"],  # PipelinedCollector, two groups, two worker processes
        [],  # lock-step (PipelinedCollector, one group): this process and one worker process
        ["env.main_envs=0"],  # lock-step over two worker processes
        # lock-step through TorchRL's Collector
        ["policy.memory=lstm", "policy.memory_size=16", "env.max_steps=10"],
    ],
    ids=["feedforward-double-buffered", "feedforward", "feedforward-workers-only", "lstm"],
)
def test_a_killed_env_worker_is_restarted_and_the_run_equals_an_uninterrupted_one(
    tiny_cfg, monkeypatch, caplog, policy
):
    """R4: SIGKILL one env worker in the middle of update 2's rollout. The pool restarts, the
    envs and RNG go back to the rollout's start, the rollout is redone, the restart is logged
    and counted in metrics.jsonl, and the run ends bitwise equal to an uninterrupted one."""
    import json
    import signal

    overrides = [
        "env.workers=2",
        "train.total_frames=256",
        "train.checkpoint_every_updates=4",
        *policy,  # a memory policy's carried state goes back to the rollout's start too
    ]
    ref_cfg = tiny_cfg(overrides, sub="reference")
    train_ppo.run(ref_cfg)

    real = train_ppo.make_ppo_env
    killed = {}

    def make_env_with_a_killer(*args, **kwargs):
        env = real(*args, **kwargs)
        pool = getattr(env, "base_env", env)
        inner_step, inner_send, calls = pool._step, pool.send_group, {"n": 0}

        def count() -> None:
            calls["n"] += 1
            if calls["n"] == 40:  # rollouts are 32 steps: this is update 2's 8th step
                pid = pool.worker_pids()[-1]
                os.kill(pid, signal.SIGKILL)
                pool._procs[-1].join(timeout=10)
                killed["pid"] = pid

        def step(td):  # lock-step: one call a step
            count()
            return inner_step(td)

        def send_group(g, actions):  # double-buffered: one call a group a step
            if g == 0:
                count()
            return inner_send(g, actions)

        pool._step, pool.send_group = step, send_group
        return env

    monkeypatch.setattr(train_ppo, "make_ppo_env", make_env_with_a_killer)
    cfg = tiny_cfg(overrides, sub="killed")
    with caplog.at_level("WARNING"):
        train_ppo.run(cfg)
    assert killed, "the worker was never killed"
    assert (
        f"pid {killed['pid']}" in caplog.text and "redoing the rollout of update 2" in caplog.text
    )
    rows = [json.loads(x) for x in open(f"{cfg.paths.output_dir}/metrics.jsonl")]
    assert [r["train/worker_restarts"] for r in rows] == [0.0, 1.0, 1.0, 1.0]
    got, ref = load_checkpoint(cfg.paths.output_dir), load_checkpoint(ref_cfg.paths.output_dir)
    for key, value in ref["model"].items():
        assert torch.equal(value, got["model"][key]), key
    assert got["ppo_state"]["frames"] == ref["ppo_state"]["frames"] == 256
    ref_rows = [json.loads(x) for x in open(f"{ref_cfg.paths.output_dir}/metrics.jsonl")]
    for a, b in zip(ref_rows, rows, strict=True):
        assert a["train/loss_policy"] == b["train/loss_policy"]
