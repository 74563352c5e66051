"""Where the configs live: the one home of the config dir, for every layer.

`GAZEBENCH_CONF_DIR` overrides it (read once, at import). Otherwise it is the `conf/` that
ships inside the installed package (a wheel maps the repo's top-level `conf/` to
`gazebench/conf/`, see setup.py), or, in a source checkout or an editable install, the
repo's `conf/`. Library code gets configs composed by Hydra; the few places that need a
config file outside a Hydra run (defaults of a helper, a benchmark) take it from
`CONF_DIR` here, never from `gazebench.cli`.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]
# The source checkout this package runs from, or None for an installed wheel.
SOURCE_ROOT: Path | None = (
    PACKAGE_DIR.parent if (PACKAGE_DIR.parent / "pyproject.toml").is_file() else None
)


def _default_conf_dir() -> Path:
    shipped = PACKAGE_DIR / "conf"
    if shipped.is_dir():
        return shipped
    if SOURCE_ROOT is not None:
        return SOURCE_ROOT / "conf"
    return shipped  # missing: the cli says so and names GAZEBENCH_CONF_DIR


CONF_DIR = Path(os.environ.get("GAZEBENCH_CONF_DIR") or _default_conf_dir())

__all__ = ["CONF_DIR", "PACKAGE_DIR", "SOURCE_ROOT"]
