"""The backbone registry (issue 9 §1): every backbone builds and runs frozen and fine-tuned,
weights load through the real path from files the tests write, and frozen PPO trains the
heads on features the env computes once per step."""

from __future__ import annotations

import urllib.error
from pathlib import Path

import pytest
import torch
from hydra.utils import get_class
from omegaconf import OmegaConf
from tensordict import TensorDict

from gazebench.models.backbones import (
    BACKBONES,
    CONV_STEM,
    SPATIAL,
    BoxBackbone,
    DinoViT,
    ResNetBackbone,
    SwAVResNet50,
    supporting,
)
from gazebench.models.factory import backbone_factory, make_actor_critic, make_frozen_features
from gazebench.models.frozen import FrozenFeatures
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.paths import CONF_DIR

CONFS = {p.stem: OmegaConf.load(p) for p in sorted((CONF_DIR / "backbone").glob("*.yaml"))}
# Those whose YAML builds one net to fine-tune; backbone=onnx runs a file (tests/test_onnx.py),
# backbone=timm any timm model (below), and box backbones are frozen only (tests/test_boxes.py).
BOX_BACKBONES = sorted(
    n for n, c in CONFS.items() if issubclass(get_class(c._target_), BoxBackbone)
)
TORCH_BACKBONES = sorted(n for n in CONFS if n not in ("onnx", "timm", *BOX_BACKBONES))


def _build(name: str, resolution: int = 32):
    return backbone_factory(OmegaConf.create({"backbone": CONFS[name]}))(
        in_channels=3, resolution=resolution
    )


def test_the_registry_is_conf_backbone_and_holds_the_papers_backbones():
    assert set(BACKBONES) == set(CONFS)
    for name, conf in CONFS.items():
        assert get_class(conf._target_) is BACKBONES[name], name
        # onnxruntime computes no gradients, and boxes carry none
        assert conf.frozen is (name == "onnx" or name in BOX_BACKBONES), name
    assert {
        "nature_cnn", "impala", "resnet18", "resnet34", "resnet50", "convnext_tiny",
        "swin_v2_t", "efficientnet_b0", "vit_b_16", "dino_vits16", "swav_resnet50",
    } <= set(BACKBONES)  # fmt: skip
    assert "vit_b_16" not in supporting(CONV_STEM) and "vit_b_16" not in supporting(SPATIAL)
    assert "resnet18" in supporting(CONV_STEM) and "swin_v2_t" in supporting(SPATIAL)


@pytest.mark.parametrize("name", TORCH_BACKBONES)
def test_every_backbone_runs_frozen_and_fine_tuned(name):
    torch.manual_seed(0)
    net = _build(name)
    x = torch.rand(3, 3, 32, 32)
    # fine-tune: a gradient reaches the backbone's parameters
    out = net.train()(x)
    assert out.shape == (3, net.out_dim) and torch.isfinite(out).all()
    (out * torch.randn_like(out)).sum().backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
    # frozen: eval mode for good, no gradient, normalisation statistics untouched
    frozen = FrozenFeatures(net)
    frozen.train()
    assert not frozen.training and not net.training
    stats = {k: v.clone() for k, v in net.state_dict().items()}
    pixels = torch.randint(0, 256, (2, 3, 32, 32, 3), dtype=torch.uint8)  # leading dims kept
    feats = frozen(pixels)
    assert feats.shape == (2, 3, net.out_dim) and feats.dtype == torch.float32
    assert not feats.requires_grad and not feats.is_inference()  # usable by the heads' backward
    assert all(torch.equal(stats[k], v) for k, v in net.state_dict().items())
    assert all(not p.requires_grad for p in frozen.parameters())
    if SPATIAL in type(net).capabilities and name not in ("nature_cnn", "impala"):
        # ImageNet-sized nets reduce by 32: at 32 px their map is one cell (test_fusion relies on it)
        assert net.features(x).shape[-2:].numel() == 1


def test_a_weights_file_loads_through_the_real_path(tmp_path):
    torch.manual_seed(1)
    source = ResNetBackbone("resnet18", resolution=32)
    path = tmp_path / "r18.pt"
    torch.save({"state_dict": _torchvision_keys(source)}, path)  # nested, as a training ckpt
    torch.manual_seed(2)
    loaded = ResNetBackbone("resnet18", resolution=32, weights=str(path))
    assert loaded.weights_source == str(path)
    for a, b in zip(source.parameters(), loaded.parameters(), strict=True):
        assert torch.equal(a, b)


def _torchvision_keys(backbone: ResNetBackbone) -> dict[str, torch.Tensor]:
    """A ResNetBackbone's weights under torchvision's names (as a released file has them)."""
    import torchvision

    net = torchvision.models.resnet18()
    net.conv1, net.bn1 = backbone.stem[0], backbone.stem[1]
    net.layer1, net.layer2, net.layer3, net.layer4 = backbone.layers
    return {k: v for k, v in net.state_dict().items() if not k.startswith("fc.")}


def test_a_file_for_another_architecture_names_its_keys(tmp_path):
    path = tmp_path / "cnn.pt"
    torch.save(_build("nature_cnn").state_dict(), path)
    with pytest.raises(ConfigError) as e:
        ResNetBackbone("resnet18", resolution=32, weights=str(path))
    msg = str(e.value)
    assert "not a resnet18 state dict" in msg and "missing bn1.bias" in msg
    assert "unexpected conv.0.bias" in msg and "\n" not in msg


def test_imagenet_offline_names_the_file_it_looked_for(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))

    def offline(*a, **k):
        raise urllib.error.URLError("no network")

    real = torch.hub.load_state_dict_from_url
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", offline)
    with pytest.raises(ConfigError) as e:
        ResNetBackbone("resnet18", resolution=32, weights="imagenet")
    msg = str(e.value)
    cached = tmp_path / "hub" / "checkpoints" / "resnet18-f37072fd.pth"
    assert str(cached) in msg and "https://download.pytorch.org/models/resnet18-f37072fd.pth" in msg
    assert "backbone.weights=<state-dict file>" in msg
    # with the file in torch's cache, `imagenet` loads it, with no network
    monkeypatch.setattr(torch.hub, "load_state_dict_from_url", real)
    torch.manual_seed(3)
    source = ResNetBackbone("resnet18", resolution=32)
    cached.parent.mkdir(parents=True)
    torch.save(_torchvision_keys(source), cached)
    monkeypatch.setattr(torch.hub, "download_url_to_file", offline)  # still no network
    loaded = ResNetBackbone("resnet18", resolution=32, weights="imagenet")
    assert loaded.weights_source == "torchvision resnet18 imagenet"
    assert torch.equal(loaded.stem[0].weight, source.stem[0].weight)


def _to_dino_layout(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """torchvision ViT keys -> DINO's released layout (the inverse of the loader's map)."""
    out = {}
    for k, v in state.items():
        if k == "class_token":
            out["cls_token"] = v
        elif k == "encoder.pos_embedding":
            out["pos_embed"] = v
        elif k.startswith("conv_proj."):
            out["patch_embed.proj." + k.split(".", 1)[1]] = v
        elif k.startswith("encoder.ln."):
            out["norm." + k.split(".", 2)[2]] = v
        elif k.startswith("encoder.layers.encoder_layer_"):
            i, rest = k.removeprefix("encoder.layers.encoder_layer_").split(".", 1)
            rest = (
                rest.replace("ln_1.", "norm1.")
                .replace("ln_2.", "norm2.")
                .replace("self_attention.in_proj_weight", "attn.qkv.weight")
                .replace("self_attention.in_proj_bias", "attn.qkv.bias")
                .replace("self_attention.out_proj.", "attn.proj.")
                .replace("mlp.0.", "mlp.fc1.")
                .replace("mlp.3.", "mlp.fc2.")
            )
            out[f"blocks.{i}.{rest}"] = v
    return out


def test_dino_weights_load_in_the_authors_layout_and_at_another_size(tmp_path):
    torch.manual_seed(4)
    source = DinoViT(resolution=32)
    path = tmp_path / "dino_deitsmall16_pretrain.pth"
    torch.save(_to_dino_layout(source.net.state_dict()), path)
    loaded = DinoViT(resolution=32, weights=str(path))
    x = torch.rand(2, 3, 32, 32)
    torch.testing.assert_close(loaded.eval()(x), source.eval()(x))
    # trained at 64 px (1 + 16 positions), run at 32 (1 + 4): the embedding is interpolated
    torch.save(_to_dino_layout(DinoViT(resolution=64).net.state_dict()), path)
    assert DinoViT(resolution=32, weights=str(path))(x).shape == (2, 384)


def test_swav_weights_load_from_the_training_checkpoint_layout(tmp_path):
    import torchvision

    torch.manual_seed(5)
    net = torchvision.models.resnet50()
    state = {f"module.{k}": v for k, v in net.state_dict().items() if not k.startswith("fc.")}
    state["module.projection_head.0.weight"] = torch.zeros(2048, 2048)
    state["module.prototypes.weight"] = torch.zeros(3000, 128)
    path = tmp_path / "swav_800ep_pretrain.pth.tar"
    torch.save(state, path)
    loaded = SwAVResNet50(resolution=32, weights=str(path))
    assert torch.equal(loaded.stem[0].weight, net.conv1.weight)


def test_frozen_ppo_stores_features_trains_only_the_heads_and_evals_from_pixels(tiny_cfg):
    from gazebench.algos.ppo_env import make_ppo_env
    from gazebench.tasks import train_ppo

    cfg = tiny_cfg(["backbone=resnet18", "backbone.frozen=true"])
    train_ppo.validate(cfg)
    torch.manual_seed(0)
    frozen = make_frozen_features(cfg)
    env = make_ppo_env(cfg, seed=0, frozen=frozen)
    ac = make_actor_critic(cfg, int(env.action_spec.space.n), frozen=frozen)
    td = env.rollout(3, ac.rollout)
    env.close()
    assert "features" in td.keys() and "pixels" not in td.keys()
    assert td["features"].shape == (2, 3, 512)  # envs x steps x ResNet18 features
    heads = {id(p) for p in ac.parameters()}
    assert not heads & {id(p) for p in frozen.parameters()}
    assert sum(p.numel() for p in ac.parameters()) < 0.01 * sum(
        p.numel() for p in frozen.parameters()
    )

    before = {k: v.clone() for k, v in frozen.state_dict().items()}
    train_ppo.run(cfg)
    state = torch.load(Path(cfg.paths.output_dir) / "checkpoints" / "latest.pt", weights_only=False)
    saved = {
        k.removeprefix("frozen."): v for k, v in state["model"].items() if k.startswith("frozen.")
    }
    assert saved.keys() == before.keys()
    # seeded the same way, the run's extractor is this one, and training left it as it was
    assert all(torch.equal(saved[k], v) for k, v in before.items())
    # eval rebuilds the policy from the checkpoint and acts on pixels: features computed for it
    ev = make_actor_critic(OmegaConf.create(state["config"]), state["n_actions"])
    ev.modules().load_state_dict(state["model"])
    ev.rollout_mode()
    pixels = torch.randint(0, 256, (4, 32, 32, 3), dtype=torch.uint8)
    obs = TensorDict({"pixels": pixels}, [4])
    with_feats = TensorDict({"features": ev.frozen(pixels)}, [4])
    assert torch.equal(ev.act(obs, greedy=True), ev.act(with_feats, greedy=True))


def test_policy_and_critic_heads_have_their_own_sizes(tiny_cfg):
    cfg = tiny_cfg(
        ["policy.hidden_sizes=[128]", "policy.critic_hidden_sizes=[32,16]", "policy.activation=elu"]
    )
    ac = make_actor_critic(cfg, 5)
    actor_net, critic_net = ac.actor.module[0].module, ac.critic.module
    widths = lambda net: [m.out_features for m in net.modules() if isinstance(m, torch.nn.Linear)]  # noqa: E731
    assert widths(actor_net) == [128, 5] and widths(critic_net) == [32, 16, 1]
    assert any(isinstance(m, torch.nn.ELU) for m in critic_net.modules())
    same = make_actor_critic(tiny_cfg(["policy.hidden_sizes=[64]"]), 5)
    assert widths(same.critic.module) == [64, 1]  # null: the critic as the policy


def test_any_timm_model_runs_frozen_and_fine_tuned_and_timm_colon_is_the_shorthand(
    tiny_cfg, tmp_path, capsys
):
    pytest.importorskip("timm")
    from gazebench.cli import _renamed
    from gazebench.tasks import train_ppo

    assert _renamed(["backbone=timm:resnet10t", "seed=1"], "train-ppo") == [
        "backbone=timm",
        "backbone.name=resnet10t",
        "seed=1",
    ]
    cfg = tiny_cfg(["backbone=timm", "backbone.name=resnet10t", "backbone.frozen=true"])
    train_ppo.validate(cfg)
    ac = make_actor_critic(cfg, 5)
    assert ac.frozen.out_dim == 512
    pixels = torch.randint(0, 256, (3, 32, 32, 3), dtype=torch.uint8)
    assert ac.act(TensorDict({"pixels": pixels}, [3])).shape == (3,)
    # a weights file through the strict loader, then a model timm does not have
    net = backbone_factory(cfg)(in_channels=3, resolution=32)
    path = tmp_path / "r10t.pt"
    torch.save(net.net.state_dict(), path)
    again = backbone_factory(OmegaConf.merge(cfg, {"backbone": {"weights": str(path)}}))(
        in_channels=3, resolution=32
    )
    assert all(torch.equal(a, b) for a, b in zip(net.parameters(), again.parameters(), strict=True))
    with pytest.raises(ConfigError, match="not a timm model"):
        train_ppo.validate(tiny_cfg(["backbone=timm", "backbone.name=resnet_nope"]))
