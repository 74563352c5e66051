"""Where the configs live: the one home of the config dir, for every layer.

`GAZEBENCH_CONF_DIR` overrides it (read once, at import); by default it is the repo's
`conf/`. Library code gets configs composed by Hydra; the few places that need a config
file outside a Hydra run (defaults of a helper, a benchmark) take it from `CONF_DIR` here,
never from `gazebench.cli`.
"""

from __future__ import annotations

import os
from pathlib import Path

CONF_DIR = Path(os.environ.get("GAZEBENCH_CONF_DIR", Path(__file__).resolve().parents[2] / "conf"))

__all__ = ["CONF_DIR"]
