"""`gazebench eval checkpoint=<run dir|file> episodes=50 split=test`: held-out evaluation.

`policy=random` and `policy=greedy_oracle` (no checkpoint) give the floor and the ceiling;
`baselines=true` runs both beside the checkpoint's policy on the same episodes."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict

from gazebench.algos.evaluation import (
    PolicyFn,
    RecurrentState,
    evaluate,
    oracle_policy,
    random_policy,
)
from gazebench.envs.factory import env_kwargs, make_single_env, reward_config, validate_env_config
from gazebench.gaze.provider import GazeTransform, make_gaze_transform
from gazebench.models.factory import backbone_input, make_actor_critic
from gazebench.models.frozen import with_box_features
from gazebench.runtime.device import resolve_device
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import write_json_atomic, write_summary
from gazebench.runtime.seeding import seed_everything
from gazebench.runtime.validate import require_bool, require_choice, require_int, value_or_none
from gazebench.tasks.train_ppo import load_policy_checkpoint

log = logging.getLogger(__name__)
POLICY_MODES = ("sample", "greedy")
# policy=...: the checkpoint's policy, or a baseline that needs no checkpoint.
POLICIES = ("trained", "random", "greedy_oracle")
# baselines=true runs these beside the trained policy; their metrics are `<prefix>/...`.
BASELINES = {"random": "eval_random", "greedy_oracle": "eval_oracle"}
_COLUMNS = {"trained": "trained", "random": "random", "greedy_oracle": "oracle"}
# The config groups eval offers (`policy` is shared with the train commands).
GROUP_CHOICES = {"policy": POLICIES}
# env keys the trained network depends on: eval cannot change them.
_MODEL_BOUND_ENV_KEYS = ("resolution", "width", "height", "actions", "stop_action")

_TABLE = [
    ("success_rate", "success_rate", "{:.3f}"),
    ("spl", "spl", "{:.3f}"),
    ("soft_spl", "soft_spl", "{:.3f}"),
    ("mean_steps (successes)", "mean_steps_success", "{:.1f}"),
    ("mean episode length", "episode_length", "{:.1f}"),
    ("coverage", "coverage", "{:.3f}"),
    ("collisions / episode", "collisions_per_episode", "{:.2f}"),
]


def eval_policy(cfg: DictConfig) -> str:
    """`policy.name`, checked together with `checkpoint` and `baselines`."""
    name = OmegaConf.select(cfg, "policy.name", default=None)
    if name not in POLICIES:
        raise ConfigError(f"policy.name={name!r}: eval's policy is one of {', '.join(POLICIES)}")
    checkpoint = value_or_none(cfg, "checkpoint")
    baselines = require_bool(cfg, "baselines")
    if name == "trained" and not checkpoint:
        raise ConfigError(
            "checkpoint is required: checkpoint=<run dir or checkpoint file> "
            "(policy=random and policy=greedy_oracle need none)"
        )
    if name != "trained" and checkpoint:
        raise ConfigError(
            f"checkpoint={checkpoint}: policy={name} takes no checkpoint; checkpoint=<run> goes "
            "with policy=trained (the default), and baselines=true adds random and greedy_oracle"
        )
    if name != "trained" and baselines:
        raise ConfigError(
            f"baselines=true compares a checkpoint's policy with random and greedy_oracle: "
            f"use it with policy=trained checkpoint=<run>, not policy={name}"
        )
    return name


def eval_env_config(cfg: DictConfig, trained: DictConfig | None) -> DictConfig:
    """The trained run's env (or, without one, `env_defaults`), with this command's `env.*`
    overrides and `split` on top."""
    base = trained.env if trained is not None else cfg.env_defaults
    env = OmegaConf.merge(base, cfg.get("env") or {})
    if trained is not None:
        for key in _MODEL_BOUND_ENV_KEYS:
            if env.get(key) != trained.env.get(key):
                raise ConfigError(
                    f"env.{key}={env.get(key)!r}: the checkpoint's policy was trained with "
                    f"{trained.env.get(key)!r}"
                )
    env.split = cfg.split
    env.curriculum_start_m = None  # the curriculum is a training aid: eval uses every start
    return env


def validate(cfg: DictConfig) -> None:
    require_int(cfg, "episodes", minimum=1)
    require_int(cfg, "num_envs", minimum=1)
    require_choice(cfg, "split", ("train", "test"))
    require_choice(cfg, "policy_mode", POLICY_MODES)
    require_bool(cfg, "video")
    resolve_device(cfg.get("device"), "device")
    trained = None
    if eval_policy(cfg) == "trained":
        trained = OmegaConf.create(load_eval_policy(str(cfg.checkpoint))["config"])
    validate_env_config(eval_env_config(cfg, trained))


def load_eval_policy(checkpoint: str) -> dict:
    """A train-ppo checkpoint (a run dir or a file), or a policy.onnx from `gazebench export`."""
    from gazebench.tasks.export import is_onnx, onnx_policy_state

    return (
        onnx_policy_state(checkpoint) if is_onnx(checkpoint) else load_policy_checkpoint(checkpoint)
    )


def run(cfg: DictConfig) -> dict[str, Any]:
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.get("threads") or os.cpu_count() or 1))
    seed_everything(int(cfg.seed))
    name = eval_policy(cfg)
    state = load_eval_policy(str(cfg.checkpoint)) if name == "trained" else None
    trained = OmegaConf.create(state["config"]) if state is not None else None
    env_cfg = eval_env_config(cfg, trained)
    validate_env_config(env_cfg)
    # Eval's own env count, not the trained run's: the episode set is a function of (seed,
    # envs, episodes), so every policy, whatever it trained with, plays the same episodes.
    n_envs = min(int(cfg.num_envs), int(cfg.episodes))
    kwargs = env_kwargs(env_cfg)
    reward = reward_config(trained.reward) if trained is not None else None
    envs = [make_single_env(kwargs, reward) for _ in range(n_envs)]

    # (policy, metrics prefix): the one asked for, then the baselines on the same episodes.
    runs = [(name, "eval")]
    if cfg.baselines:
        runs += list(BASELINES.items())
    video = (
        VideoRecorder(run_dir / "eval.mp4", envs, int(cfg.video_episodes)) if cfg.video else None
    )
    metrics: dict[str, float] = {}
    episodes: dict[str, list[dict]] = {}
    builders = {
        "trained": lambda: _trained_policy(cfg, state),
        "random": lambda: (random_policy(envs[0].action_space.n, int(cfg.seed)), None),
        "greedy_oracle": lambda: (oracle_policy(envs), None),
    }
    # oracle_boxes' observations come from the env's segmentation
    segmentation = trained is not None and backbone_input(trained) != "pixels"
    for k, (policy_name, prefix) in enumerate(runs):
        policy, gaze = builders[policy_name]()
        result = evaluate(
            envs,
            policy,
            int(cfg.episodes),
            seed=int(cfg.seed),
            on_frame=video.frame if video is not None and k == 0 else None,
            gaze=gaze,
            with_segmentation=segmentation and policy_name == "trained",
        )
        summary = result.summary()  # eval/<measure>
        metrics.update({f"{prefix}/{key.split('/', 1)[1]}": v for key, v in summary.items()})
        episodes[policy_name] = result.episodes
    for env in envs:
        env.close()
    if video is not None:
        video.close()
    if cfg.baselines:
        floor = metrics["eval_random/success_rate"]
        metrics["eval/success_vs_random"] = (
            metrics["eval/success_rate"] / floor if floor > 0 else float("nan")
        )
    checkpoint = str(cfg.checkpoint) if cfg.checkpoint else None
    payload = {
        "checkpoint": checkpoint,
        "policy": name,
        "split": cfg.split,
        "metrics": metrics,
        "episodes": episodes[name],
    }
    if cfg.baselines:
        payload["baselines"] = {b: {"episodes": episodes[b]} for b in BASELINES}
    write_json_atomic(run_dir / "eval.json", payload)
    print_table(
        metrics,
        [(_COLUMNS[p], prefix) for p, prefix in runs],
        title=f"eval on {cfg.episodes} {cfg.split} episodes",
    )
    task = task_note(env_cfg)
    if task:
        print(task)
    write_summary(cfg, metrics, checkpoint=checkpoint, policy=name, task_note=task)
    return metrics


def _trained_policy(cfg: DictConfig, state: dict) -> tuple[PolicyFn, GazeTransform | None]:
    """The checkpoint's actor and its gaze transform, built by training's own factories."""
    trained = OmegaConf.create(state["config"])
    device = resolve_device(cfg.get("device"), "device")
    greedy = cfg.policy_mode == "greedy"
    gaze_cfg = trained.get("gaze") or OmegaConf.create({"source": "none"})
    # A run made before the config recorded the resolved gaze.pt kept its path beside it.
    if gaze_cfg.get("source") == "learned" and state.get("gaze_checkpoint"):
        trained.gaze.checkpoint = state["gaze_checkpoint"]
    transform = make_gaze_transform(trained, int(cfg.seed), device=device)
    if "onnx" in state:  # an exported policy: onnxruntime on the CPU
        from gazebench.tasks.export import onnx_policy_fn

        return onnx_policy_fn(state, greedy), transform
    ac = make_actor_critic(trained, int(state["n_actions"]), device=device)
    ac.modules().load_state_dict(state["model"])
    ac.rollout_mode()
    memory = RecurrentState.of(ac) if ac.state_keys else None
    boxes = ac.frozen is not None and hasattr(ac.frozen.backbone, "blind")

    def policy(obs: TensorDict, infos: Any, idx: list[int]) -> torch.Tensor:
        if boxes:  # box observations: compute them here, and mark the steps with no box
            obs = with_box_features(ac.frozen, obs)
        if memory is not None:
            obs = memory.into(obs, idx)
        actions, nxt = ac.act_with_state(obs.to(device) if device.type != "cpu" else obs, greedy)
        if memory is not None:
            memory.keep(nxt.cpu(), idx)
        return actions.cpu()

    return policy, transform


def task_note(env_cfg: DictConfig) -> str | None:
    """A line saying the evaluated task is easier than the default one, or None."""
    limit = env_cfg.get("start_max_geodesic_m")
    if limit is None:
        return None
    return (
        f"note: an easier task than the default: every start lies within {limit:g} m "
        f"(geodesic) of a success cell, episodes of at most {env_cfg.max_steps} steps"
    )


def print_table(metrics: dict[str, float], columns: list[tuple[str, str]], title: str) -> None:
    """One rich table: a row per measure, a column per (label, metrics prefix)."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    table.add_column("measure")
    for label, _ in columns:
        table.add_column(label, justify="right")

    def cell(key: str, fmt: str) -> str:
        value = metrics.get(key, float("nan"))
        return "n/a" if value != value else fmt.format(value)

    for label, key, fmt in _TABLE:
        table.add_row(label, *(cell(f"{prefix}/{key}", fmt) for _, prefix in columns))
    if "eval/gaze_iou" in metrics:
        table.add_row("gaze-object IoU", *(cell(f"{p}/gaze_iou", "{:.3f}") for _, p in columns))
    if "eval/blindness" in metrics:  # box observations: steps with no box at all
        table.add_row("blindness", *(cell(f"{p}/blindness", "{:.3f}") for _, p in columns))
    Console().print(table)
    if "eval/success_vs_random" in metrics:
        Console().print(f"success vs random: {cell('eval/success_vs_random', '{:.2f}x')}")


def letterbox(img: np.ndarray, height: int, width: int, fill: int = 0) -> np.ndarray:
    """``img`` scaled to fit ``height`` x ``width`` (aspect ratio kept), centred on a
    ``fill`` background."""
    import cv2

    scale = min(height / img.shape[0], width / img.shape[1])
    h = max(1, min(height, int(round(img.shape[0] * scale))))
    w = max(1, min(width, int(round(img.shape[1] * scale))))
    out = np.full((height, width, img.shape[2]), fill, dtype=img.dtype)
    y, x = (height - h) // 2, (width - w) // 2
    out[y : y + h, x : x + w] = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    return out


class VideoRecorder:
    """mp4 of the first few episodes: the egocentric view beside the top-down trajectory,
    letterboxed to one size for every layout."""

    def __init__(self, path: Path, envs: list, episodes: int, size: int = 256):
        import imageio.v2 as imageio

        self.envs, self.episodes, self.size = envs, episodes, size
        self._writer = imageio.get_writer(str(path), fps=6, codec="libx264", macro_block_size=1)
        self._trajectory: dict[int, list[np.ndarray]] = {}

    def frame(
        self, env_index: int, episode: int, obs: np.ndarray, info: dict, heat: np.ndarray | None
    ) -> None:
        if episode >= self.episodes or env_index != 0:
            return
        import cv2

        from gazebench.envs.kitchen.preview import draw_trajectory, top_down_map

        traj = self._trajectory.setdefault(episode, [])
        traj.append(np.asarray(info["position"], dtype=np.float32))
        ego = cv2.resize(obs, (self.size, self.size), interpolation=cv2.INTER_NEAREST)
        if heat is not None:  # the gaze heatmap as a JET overlay
            colour = cv2.applyColorMap(
                (np.clip(heat, 0, 1) * 255).astype(np.uint8), cv2.COLORMAP_JET
            )[..., ::-1]
            colour = cv2.resize(colour, (self.size, self.size), interpolation=cv2.INTER_LINEAR)
            ego = cv2.addWeighted(ego, 0.6, colour, 0.4, 0.0)
        env = self.envs[env_index].unwrapped
        top = draw_trajectory(top_down_map(env), env, traj)
        # Layouts differ in size; a movie's frames may not (x264 also wants even sizes).
        top = letterbox(top, self.size, self.size)
        self._writer.append_data(np.concatenate([ego, top], axis=1))

    def close(self) -> None:
        self._writer.close()
