"""debug=tiny shrinks every command, and records no other command's keys in its run config."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from gazebench import cli
from gazebench.runtime.paths import CONF_DIR
from gazebench.runtime.rundir import register_resolvers
from gazebench.tasks.registry import TASKS

# a command whose config makes you choose a group (data's action) gets its first option
_REQUIRED = {"data": ["action=kitchen-gaze"]}


def _leaves(node: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for k, v in node.items():
        out |= _leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}"}
    return out


def _compose(config_name: str, overrides: list[str]) -> dict:
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name, overrides=[*_REQUIRED.get(config_name, []), *overrides])
    return OmegaConf.to_container(cfg, resolve=False)


@pytest.mark.parametrize("config_name", sorted({t.config_name for t in TASKS.values()}))
def test_debug_tiny_sets_only_keys_of_that_command(config_name):
    register_resolvers()
    plain, tiny = _compose(config_name, []), _compose(config_name, ["debug=tiny"])
    assert tiny["name"] == "tiny"
    leaked = _leaves(tiny) - _leaves(plain)
    if config_name == "eval":  # eval's env starts empty: env.* overrides the checkpoint's env
        leaked = {k for k in leaked if not k.startswith("env.")}
    assert not leaked, f"{config_name} at debug=tiny has keys it does not have: {sorted(leaked)}"


def test_debug_tiny_still_shrinks_each_trainer():
    register_resolvers()
    ppo = _compose("train_ppo", ["debug=tiny"])
    assert (ppo["env"]["resolution"], ppo["train"]["total_frames"]) == (32, 256)
    gaze = _compose("train_gaze", ["debug=tiny"])
    assert (gaze["gaze_train"]["epochs"], gaze["dataset"]["generate"]["n"]) == (2, 24)
    tagil = _compose("train_tagil", ["debug=tiny"])
    assert (tagil["bc"]["epochs"], tagil["dataset"]["synth"]["trials"]) == (2, 3)
    assert _compose("eval", ["debug=tiny"])["episodes"] == 3
    assert _compose("bench", ["debug=tiny"])["bench"]["seconds"] == 0.5


def test_debug_null_is_the_old_spelling_of_none():
    assert cli._renamed(["debug=null"], "train-ppo") == ["debug=none"]
