"""`gazebench data <action>`: synthetic datasets and environment previews.

- `preview-env`: a PNG of a layout, the top-down map beside egocentric frames;
- `kitchen-gaze`: a fixation dataset of KitchenSearch views in the SALICON layout
  (`gazebench.gaze.data.kitchen_gaze`);
- `atari-head-synth`: scripted demonstrations in the Atari-HEAD format
  (`gazebench.gaze.data.atari_synth`).

Each action's keys and defaults are in conf/action/<action>.yaml.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from gazebench.envs.factory import env_kwargs, validate_env_config
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.validate import require_bool, require_int, require_number, value_or_none

ACTIONS = ("preview-env", "kitchen-gaze", "atari-head-synth")


def _action(cfg: DictConfig) -> str:
    action = value_or_none(cfg, "action")
    if action not in ACTIONS:
        raise ConfigError(
            f"data action {action!r}: must be one of {', '.join(ACTIONS)} (gazebench data <action>)"
        )
    return action


def _validate_kitchen_gaze(cfg: DictConfig) -> None:
    from gazebench.gaze.data.kitchen_gaze import validate_kitchen_gaze_config

    validate_env_config(cfg.env)
    validate_kitchen_gaze_config(cfg)
    if cfg.out is not None:
        images = Path(str(cfg.out)) / "images"
        if images.is_dir() and any(images.iterdir()):
            raise ConfigError(
                f"out={cfg.out}: already holds a dataset (images/); choose an empty folder"
            )


def _validate_atari_head_synth(cfg: DictConfig) -> None:
    from gazebench.gaze.data.atari_head import normalise_game_name
    from gazebench.gaze.data.atari_synth import synth_games

    games = synth_games()
    if normalise_game_name(str(cfg.game)) not in {normalise_game_name(g) for g in games}:
        raise ConfigError(
            f"game={cfg.game!r}: has no synthetic demonstrator; choose one of {', '.join(games)}"
        )
    require_int(cfg, "trials", minimum=1)
    if cfg.frames is not None:  # null: the game's default
        require_int(cfg, "frames", minimum=1)
    require_int(cfg, "frameskip", minimum=1)
    require_number(cfg, "repeat_action_probability", 0.0, 1.0)
    require_bool(cfg, "as_zip")
    require_bool(cfg, "overwrite")


def validate(cfg: DictConfig) -> None:
    action = _action(cfg)
    if action == "preview-env":
        validate_env_config(cfg.env)
        require_int(cfg, "frames", minimum=1)
    elif action == "kitchen-gaze":
        _validate_kitchen_gaze(cfg)
    else:
        _validate_atari_head_synth(cfg)


def run(cfg: DictConfig) -> dict[str, Any]:
    action = _action(cfg)
    run_dir = Path(cfg.paths.output_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if action == "preview-env":
        from gazebench.envs.kitchen.preview import write_preview

        out = Path(cfg.out) if cfg.out else run_dir / "preview.png"
        kwargs = env_kwargs(cfg.env)
        layout_seed = kwargs.pop("layout_seed")
        split = kwargs.pop("split")
        write_preview(out, layout_seed=layout_seed, split=split, n_frames=int(cfg.frames), **kwargs)
        print(f"preview={out}")
        result: dict[str, Any] = {"preview": str(out)}
    elif action == "kitchen-gaze":
        from gazebench.gaze.data.kitchen_gaze import kitchen_gaze_from_config

        out = Path(cfg.out) if cfg.out else run_dir
        written = kitchen_gaze_from_config(cfg, env_kwargs(cfg.env), out, int(cfg.seed))
        print(f"dataset={out}")
        result = {
            "dataset": str(out),
            "images": written.counts,
            "layout_seeds": written.layout_seeds,
            "target_visible": written.target_visible,
        }
    else:
        from gazebench.gaze.data.atari_synth import write_synth_from_config

        out = Path(cfg.out) if cfg.out else run_dir
        try:
            written = write_synth_from_config(out, cfg, int(cfg.seed))
        except ValueError as e:  # an existing game folder (overwrite=false)
            raise ConfigError(
                f"out={out}: {str(e).replace('overwrite=True', 'overwrite=true')}"
            ) from e
        print(f"dataset={out}")
        result = {
            "dataset": str(out),
            "game": written.game,
            "trials": len(written.trials),
            "frames": sum(len(t.frame_ids) for t in written.trials),
            "hard_fraction": written.hard_fraction,
        }
    write_summary(cfg, result)
    return result
