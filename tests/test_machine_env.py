"""`import gazebench` sets OpenMP's spin count before torch loads, unless the user set one."""

import json
import os
import subprocess
import sys


def _child(env_extra: dict[str, str | None]) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "GOMP_SPINCOUNT"}
    env.update({k: v for k, v in env_extra.items() if v is not None})
    code = (
        "import gazebench, json, os\n"
        "from gazebench.runtime.machine import machine_info\n"
        "print(json.dumps([os.environ.get('GOMP_SPINCOUNT'), machine_info()['gomp_spincount']]))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_spincount_default_is_set_and_recorded():
    assert _child({}) == ["10000", "10000"]


def test_spincount_of_the_user_is_kept():
    assert _child({"GOMP_SPINCOUNT": "300000"}) == ["300000", "300000"]
