"""Configs under test (issue 11 §1): every option of every config group that a command uses is
composed for that command at debug=tiny, the way the CLI does it (`precheck`: Hydra
composition, then the command's `validate`). Each one composes and validates, or is refused
with one ConfigError line. Which ones are refused is pinned below, so that a YAML file that
stops composing, or an option that starts being refused, fails here and not in a user's run.

The groups and their options are read from conf/, not listed by hand: a new YAML file is
tested as it lands.
"""

from __future__ import annotations

import importlib
import re

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra

from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import group_options, precheck
from gazebench.runtime.paths import CONF_DIR
from gazebench.runtime.rundir import register_resolvers
from gazebench.tasks.registry import TASKS

pytestmark = pytest.mark.slow  # ~100 compositions and validations: a minute or two

SKIP_GROUPS = {"hydra", "local", "paths", "debug"}  # debug=tiny is applied to every case


def _base(config_name: str) -> list[str]:
    """debug=tiny, plus the first option of any group the command makes you choose (e.g.
    `gazebench data action=...`)."""
    from hydra.errors import ConfigCompositionException

    register_resolvers()
    # bench ppo times SB3's NatureCNN, which has no padding: 36 px is its smallest input
    base = ["debug=tiny", *(["env.resolution=36"] if config_name == "bench" else [])]
    while True:
        GlobalHydra.instance().clear()
        try:
            with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
                compose(config_name, overrides=base)
            return base
        except ConfigCompositionException as e:
            m = re.search(r"You must specify '([\w/]+)'", str(e))
            if not m:
                raise
            base.append(f"{m.group(1)}={group_options(CONF_DIR, m.group(1))[0]}")


def _groups_of(config_name: str) -> list[str]:
    """The config groups a command's composed config chose an option of."""
    base = _base(config_name)
    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose(config_name, overrides=base, return_hydra_config=True)
    choices = cfg.hydra.runtime.choices
    return sorted(
        g for g in choices if g.split("/")[0] not in SKIP_GROUPS and (CONF_DIR / g).is_dir()
    )


_first: dict[str, str] = {}
for _name, _task in TASKS.items():  # one command per config (sweep shares train-ppo's)
    _first.setdefault(_task.config_name, _name)
COMMANDS = sorted(_first.items())
CASES = [
    pytest.param(command, config_name, group, option, id=f"{command}:{group}={option}")
    for config_name, command in COMMANDS
    for group in _groups_of(config_name)
    for option in group_options(CONF_DIR, group)
]

# (command, group=option) that are refused with one line, and why. Everything else must compose
# and validate.
NO_GAZE_RUN = "no train-gaze run under"  # gaze=learned (auto) with no train-gaze run yet
NOT_THIS_COMMANDS = "is a preset of another command"  # an experiment of another command's groups
REFUSED = {
    ("ablate", "ablation=complexity"): NO_GAZE_RUN,
    ("ablate", "ablation=fusion"): NO_GAZE_RUN,
    ("ablate", "ablation=fusion_complexity"): NO_GAZE_RUN,
    ("ablate", "ablation=fusion_complexity_conv"): NO_GAZE_RUN,
    # train=default is the block every trainer shares; train-ppo's own keys are train=ppo's
    ("train-ppo", "train=default"): "train.precision is required but missing",
    ("ablate", "ablation=seed000"): NO_GAZE_RUN,
    ("train-ppo", "gaze=learned"): NO_GAZE_RUN,
    ("train-ppo", "fusion=bottleneck"): NO_GAZE_RUN,  # the default gaze source is auto
    ("train-ppo", "fusion=channel"): NO_GAZE_RUN,
    ("train-ppo", "fusion=weighted"): NO_GAZE_RUN,
    ("train-ppo", "experiment=seed000_full"): NO_GAZE_RUN,
    ("train-ppo", "experiment=seed000_full_gaze"): NOT_THIS_COMMANDS,
    ("train-gaze", "experiment=seed000_full"): NOT_THIS_COMMANDS,
    ("train-tagil", "experiment=seed000_full"): NOT_THIS_COMMANDS,
    ("train-tagil", "experiment=seed000_full_gaze"): NOT_THIS_COMMANDS,
    ("train-gaze", "dataset=atari_head"): "use dataset=salicon or gaze_model=agil|tgaze",
    ("train-gaze", "gaze_model=agil"): "use dataset=atari_head",
    ("train-gaze", "gaze_model=tgaze"): "use dataset=atari_head",
    ("train-tagil", "dataset=salicon"): "train-tagil clones Atari demonstrations",
    ("train-tagil", "imitation=agil"): "make one with: gazebench train-gaze gaze_model=agil",
    ("train-tagil", "imitation=tagil"): "make one with: gazebench train-gaze gaze_model=tgaze",
    ("eval", "policy=trained"): "checkpoint is required",
    ("train-ppo", "backbone=onnx"): "backbone=onnx needs the model file",
    ("bench", "backbone=onnx"): "backbone=onnx needs the model file",
    ("train-ppo", "backbone=timm"): "backbone=timm needs a model",
    # Peek-a-bot's paper profile names SwinV2-T's ImageNet weights, absent offline
    ("train-ppo", "experiment=peekabot"): "swin_v2_t's weights are not in torch's cache",
    ("ablate", "ablation=peekabot_rl"): "swin_v2_t's weights are not in torch's cache",
    (
        "ablate",
        "ablation=peekabot_backbones",
    ): "fasterrcnn_mobilenet_v3_large_fpn's weights are not",
    ("bench", "backbone=timm"): "backbone=timm needs a model",
    # the bench cases run at 36 px (bench ppo's minimum), which no 16-pixel patch grid divides
    ("bench", "backbone=dino_vits16"): "use a multiple of 16",
    ("bench", "backbone=vit_b_16"): "use a multiple of 16",
    # conf/policy holds PPO heads, imitation nets and eval's policies; each command takes its own
    **{
        (command, f"policy={p}"): "choose one of: actor_critic"
        for command in ("train-ppo", "bench")
        for p in ("agil", "bc", "greedy_oracle", "random", "tagil", "trained")
    },
    **{
        (command, f"experiment={e}"): NOT_THIS_COMMANDS
        for command in ("train-gaze", "train-tagil")
        for e in ("peekabot", "peekabot_short")
    },
    **{
        ("train-tagil", f"policy={p}"): "choose one of: bc, agil, tagil"
        for p in ("actor_critic", "greedy_oracle", "random", "trained")
    },
    **{
        ("eval", f"policy={p}"): "choose one of: trained, random, greedy_oracle"
        for p in ("actor_critic", "agil", "bc", "tagil")
    },
}


@pytest.fixture(autouse=True)
def _empty_runs_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("GAZEBENCH_RUNS_DIR", str(tmp_path / "runs"))


@pytest.fixture(autouse=True)
def _offline_weights(tmp_path, monkeypatch):
    """An empty torch hub cache and no downloads, as on a fresh offline machine: presets that
    name ImageNet weights are refused at config time, and no test downloads a network."""
    import urllib.error

    import torch

    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))

    def offline(*a, **k):
        raise urllib.error.URLError("offline (tests)")

    monkeypatch.setattr(torch.hub, "download_url_to_file", offline)


def test_every_command_has_cases():
    commands = {c.values[0] for c in CASES}
    assert {"train-ppo", "train-gaze", "train-tagil", "eval", "ablate"} <= commands


@pytest.mark.parametrize("command,config_name,group,option", CASES)
def test_every_option_composes_and_validates_or_is_refused_in_one_line(
    command, config_name, group, option
):
    module = importlib.import_module(TASKS[command].module)
    validate = getattr(module, "validate", None)
    key = (command, f"{group}={option}")
    try:
        precheck(
            CONF_DIR,
            config_name,
            [
                *[b for b in _base(config_name) if not b.startswith(f"{group}=")],
                f"{group}={option}",
            ],
            False,
            validate,
            getattr(module, "GROUP_CHOICES", None),
        )
    except ConfigError as e:
        message = str(e)
        assert "\n" not in message
        assert key in REFUSED, f"{command} {group}={option} is refused: {message}"
        assert REFUSED[key] in message, message
        return
    assert key not in REFUSED, f"{command} {group}={option} now composes: update REFUSED"
