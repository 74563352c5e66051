"""`gazebench eval checkpoint=<run dir|file> episodes=50 split=test`: held-out evaluation."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from gazebench.algos.evaluation import evaluate
from gazebench.envs.factory import env_kwargs, make_single_env, reward_config, validate_env_config
from gazebench.models.factory import make_actor_critic
from gazebench.runtime.device import resolve_device
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import write_json_atomic, write_summary
from gazebench.runtime.seeding import seed_everything
from gazebench.runtime.validate import require_choice, require_int, value_or_none
from gazebench.tasks.train_ppo import load_policy_checkpoint

log = logging.getLogger(__name__)
POLICY_MODES = ("sample", "greedy")
# env keys the trained network depends on: eval cannot change them.
_MODEL_BOUND_ENV_KEYS = ("resolution", "actions", "stop_action")

_TABLE = [
    ("success_rate", "eval/success_rate", "{:.3f}"),
    ("spl", "eval/spl", "{:.3f}"),
    ("soft_spl", "eval/soft_spl", "{:.3f}"),
    ("mean_steps (successes)", "eval/mean_steps_success", "{:.1f}"),
    ("mean episode length", "eval/episode_length", "{:.1f}"),
    ("coverage", "eval/coverage", "{:.3f}"),
    ("collisions / episode", "eval/collisions_per_episode", "{:.2f}"),
]


def _checkpoint_arg(cfg: DictConfig) -> str:
    value = value_or_none(cfg, "checkpoint")
    if not value:
        raise ConfigError("checkpoint is required: checkpoint=<run dir or checkpoint file>")
    return str(value)


def eval_env_config(cfg: DictConfig, trained: DictConfig) -> DictConfig:
    """The trained run's env, with this command's `env.*` overrides and `split` on top."""
    env = OmegaConf.merge(trained.env, cfg.get("env") or {})
    for key in _MODEL_BOUND_ENV_KEYS:
        if env[key] != trained.env[key]:
            raise ConfigError(
                f"env.{key}={env[key]!r}: the checkpoint's policy was trained with {trained.env[key]!r}"
            )
    env.split = cfg.split
    return env


def validate(cfg: DictConfig) -> None:
    require_int(cfg, "episodes", minimum=1)
    require_choice(cfg, "split", ("train", "test"))
    require_choice(cfg, "policy_mode", POLICY_MODES)
    resolve_device(cfg.get("device"), "device")
    state = load_policy_checkpoint(_checkpoint_arg(cfg))
    validate_env_config(eval_env_config(cfg, OmegaConf.create(state["config"])))


def run(cfg: DictConfig) -> dict[str, Any]:
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(int(cfg.get("threads") or os.cpu_count() or 1))
    seed_everything(int(cfg.seed))
    state = load_policy_checkpoint(_checkpoint_arg(cfg))
    trained = OmegaConf.create(state["config"])
    env_cfg = eval_env_config(cfg, trained)
    validate_env_config(env_cfg)
    device = resolve_device(cfg.get("device"), "device")
    ac = make_actor_critic(trained, int(state["n_actions"]), device=device)
    ac.modules().load_state_dict(state["model"])
    ac.modules().eval()

    n_envs = min(int(env_cfg.num_envs), int(cfg.episodes))
    kwargs = env_kwargs(env_cfg)
    envs = [make_single_env(kwargs, reward_config(trained.reward)) for _ in range(n_envs)]
    mode = ExplorationType.DETERMINISTIC if cfg.policy_mode == "greedy" else ExplorationType.RANDOM
    source = eval_gaze_source(trained, state, int(cfg.seed), device)

    @torch.no_grad()
    def policy(obs: torch.Tensor, heat: torch.Tensor | None, *_: Any) -> torch.Tensor:
        td = TensorDict({"pixels": obs}, batch_size=[obs.shape[0]])
        if heat is not None:
            td["gaze"] = (heat.clamp(0, 1) * 255).round().to(torch.uint8).unsqueeze(1)
        with set_exploration_type(mode):
            if device.type != "cpu":
                td = td.to(device)
            return ac.actor(ac.encoder(td))["action"].cpu()

    from gazebench.gaze.data.observer import part_kind_map

    def gaze_fn(obs: torch.Tensor, infos: list[dict], idx: list[int]) -> torch.Tensor:
        extras = None
        if source.needs_segmentation:
            seg = np.stack([part_kind_map(envs[i]) for i in idx]).astype(np.int32)
            masks = np.stack([info["target_mask"] for info in infos])
            extras = TensorDict(
                {"segmentation": torch.from_numpy(seg), "target_mask": torch.from_numpy(masks)},
                batch_size=[len(idx)],
            )
        return source(obs, extras)

    video = (
        VideoRecorder(run_dir / "eval.mp4", envs, int(cfg.video_episodes)) if cfg.video else None
    )
    result = evaluate(
        envs,
        policy,
        int(cfg.episodes),
        seed=int(cfg.seed),
        on_frame=video.frame if video else None,
        gaze=gaze_fn if source is not None else None,
        gaze_threshold=float(trained.reward.get("gaze_threshold", 0.3)),
    )
    for env in envs:
        env.close()
    if video is not None:
        video.close()
    metrics = result.summary()
    write_json_atomic(
        run_dir / "eval.json",
        {
            "checkpoint": str(cfg.checkpoint),
            "split": cfg.split,
            "metrics": metrics,
            "episodes": result.episodes,
        },
    )
    print_table(metrics, title=f"eval on {cfg.episodes} {cfg.split} episodes")
    write_summary(cfg, metrics, checkpoint=str(cfg.checkpoint))
    return metrics


def eval_gaze_source(trained: DictConfig, state: dict, seed: int, device: Any = "cpu"):
    """The gaze source the policy was trained with (a learned one from the same gaze.pt)."""
    from gazebench.gaze.provider import make_gaze_source

    gaze_cfg = trained.get("gaze") or OmegaConf.create({"source": "none"})
    if gaze_cfg.source == "learned":
        gaze_cfg = OmegaConf.merge(
            gaze_cfg, {"checkpoint": state.get("gaze_checkpoint") or gaze_cfg.checkpoint}
        )
    return make_gaze_source(gaze_cfg, int(trained.env.resolution), seed, device=device)


def print_table(metrics: dict[str, float], title: str) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    table.add_column("measure")
    table.add_column("value", justify="right")
    for label, key, fmt in _TABLE:
        value = metrics.get(key, float("nan"))
        table.add_row(label, "n/a" if value != value else fmt.format(value))
    if "eval/gaze_iou" in metrics:
        table.add_row("gaze-object IoU", f"{metrics['eval/gaze_iou']:.3f}")
    Console().print(table)


class VideoRecorder:
    """mp4 of the first few episodes: the egocentric view beside the top-down trajectory."""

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
        top = cv2.resize(
            top, (int(top.shape[1] * self.size / top.shape[0]) // 2 * 2, self.size)
        )  # x264: even sizes
        self._writer.append_data(np.concatenate([ego, top], axis=1))

    def close(self) -> None:
        self._writer.close()
