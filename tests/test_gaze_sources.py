"""Gaze sources are classes named by their conf/gaze/*.yaml (`_target_`): a new source is one
GazeSource subclass and one YAML file; run configs recorded before the files named their
class (only `source`) still build the same source."""

from __future__ import annotations

import pytest
import torch
from omegaconf import OmegaConf

from gazebench.gaze import provider
from gazebench.gaze.provider import GazeSource, gaze_class, make_gaze_source, needs
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import group_options
from gazebench.runtime.paths import CONF_DIR


class ConstantGaze(GazeSource):
    """A test source: the same heatmap everywhere."""

    def __call__(self, pixels, extras=None):
        return torch.full(pixels.shape[:-1], 0.5)


@pytest.mark.parametrize("name", group_options(CONF_DIR, "gaze"))
def test_every_gaze_file_names_a_gaze_source_class_or_none(name):
    node = OmegaConf.load(CONF_DIR / "gaze" / f"{name}.yaml")
    if node.source in ("none", "auto"):  # no source, or resolved to learned/none per run
        assert "_target_" not in node
        return
    cls = gaze_class(node)
    assert issubclass(cls, GazeSource) and cls.__name__.lower().startswith(node.source)


def test_a_new_source_is_a_class_and_a_yaml_node(tiny_cfg):
    cfg = tiny_cfg(
        ["gaze=saliency", f"gaze._target_={__name__}.ConstantGaze", "gaze.source=constant"]
    )
    from gazebench.tasks import train_ppo

    train_ppo.validate(cfg)  # no list of source names to edit
    source = make_gaze_source(cfg.gaze, 32, 0)
    assert isinstance(source, ConstantGaze)
    heat = source(torch.zeros(2, 32, 32, 3, dtype=torch.uint8))
    assert heat.shape == (2, 32, 32) and float(heat.max()) == 0.5
    assert needs(cfg) == {"with_mask": False, "with_segmentation": False}


def test_the_observer_class_says_what_the_env_must_emit(tiny_cfg):
    cfg = tiny_cfg(["gaze=observer"])
    assert needs(cfg) == {"with_mask": True, "with_segmentation": True}


def test_a_recorded_config_without_a_target_builds_the_same_class():
    for source, cls in (("saliency", provider.SaliencyGaze), ("observer", provider.ObserverGaze)):
        assert gaze_class(OmegaConf.create({"source": source})) is cls
    assert gaze_class(OmegaConf.create({"source": "none"})) is None


@pytest.mark.parametrize(
    "node,needle",
    [
        ({"source": "x", "_target_": "no.such.Module"}, "gaze._target_='no.such.Module'"),
        ({"source": "x", "_target_": "collections.OrderedDict"}, "not a gazebench.gaze"),
        ({"source": "telepathy"}, "gaze.source='telepathy': must be one of"),
    ],
)
def test_a_bad_gaze_class_is_one_line(node, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(".", r"\.")):
        gaze_class(OmegaConf.create(node))
