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


_CPUINFO = """processor\t: 0
vendor_id\t: AuthenticAMD
cpu family\t: 26
model\t\t: 2
model name\t: AMD EPYC
flags\t\t: fpu sse2 avx2 avx512f avx512_bf16 avx512_vnni

processor\t: 1
cpu family\t: 99
model name\t: other
"""


def test_cpu_identity_tells_generations_apart():
    """Two CPUs that both call themselves "AMD EPYC" differ in family and vector extensions."""
    from gazebench.runtime.machine import cpu_id, cpu_isa, cpu_text, parse_cpuinfo

    info = parse_cpuinfo(_CPUINFO)
    assert info["model name"] == "AMD EPYC"  # the first processor's fields, not the second's
    assert cpu_id(info) == "family 26 model 2"
    assert cpu_isa(info) == ["avx2", "avx512f", "avx512_vnni", "avx512_bf16"]
    m = {"cpu_model": "AMD EPYC", "cpu_id": cpu_id(info), "cpu_isa": cpu_isa(info)}
    assert cpu_text(m) == "AMD EPYC (family 26 model 2; avx2 avx512f avx512_vnni avx512_bf16)"
    zen2 = parse_cpuinfo(_CPUINFO.replace("26", "23", 1).replace(" avx512f avx512_bf16", ""))
    assert cpu_text(
        {"cpu_model": "AMD EPYC", "cpu_id": cpu_id(zen2), "cpu_isa": cpu_isa(zen2)}
    ) != (cpu_text(m))
    # records written before cpu_id existed still print
    assert cpu_text({"cpu_model": "Intel(R) Xeon(R) Processor"}) == "Intel(R) Xeon(R) Processor"
    assert cpu_id({}) is None and cpu_isa({}) == []
