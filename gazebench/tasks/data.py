"""`gazebench data <action>`: synthetic datasets and environment previews."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from omegaconf import DictConfig
from omegaconf.errors import MissingMandatoryValue

from gazebench.envs.factory import env_kwargs, validate_env_config
from gazebench.runtime.errors import ConfigError
from gazebench.runtime.hydra_entry import write_summary
from gazebench.runtime.validate import require_int

ACTIONS = ("preview-env",)


def _action(cfg: DictConfig) -> str:
    try:
        action = cfg.action
    except MissingMandatoryValue:
        action = None
    if action not in ACTIONS:
        raise ConfigError(
            f"data action {action!r}: must be one of {', '.join(ACTIONS)} (gazebench data <action>)"
        )
    return action


def validate(cfg: DictConfig) -> None:
    if _action(cfg) == "preview-env":
        validate_env_config(cfg.env)
        require_int(cfg, "frames", minimum=1)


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
        result = {"preview": str(out)}
    write_summary(cfg, result)
    return result
