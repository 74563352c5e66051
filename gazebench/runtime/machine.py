"""What machine a figure was measured on: CPU model, cores, torch threads, GPU.

Machines of one kind differ in CPU model, so every throughput figure is printed and stored
beside this description. The model name alone can hide the difference: "AMD EPYC" has named
both a Zen 2 (family 23, AVX2 only) and a Zen 5 (family 26, AVX-512 with bf16) here, 2.4x
apart in PPO frames/s. So the description carries the CPU's family and model numbers and the
vector extensions that oneDNN picks its kernels by.
"""

from __future__ import annotations

import os
import platform
import socket
from functools import lru_cache

import torch

# The extensions that decide which fp32/bf16 kernels oneDNN can use, as /proc/cpuinfo spells them.
ISA_FLAGS = ("avx2", "avx512f", "avx512_vnni", "avx512_bf16", "amx_tile", "amx_bf16")


def parse_cpuinfo(text: str) -> dict[str, str]:
    """The first processor's fields of a /proc/cpuinfo text, with lower-cased keys."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            if fields:
                break
            continue
        key, _, value = line.partition(":")
        fields.setdefault(key.strip().lower(), value.strip())
    return fields


@lru_cache(maxsize=1)
def _cpuinfo() -> dict[str, str]:
    """This machine's parse_cpuinfo (Linux); {} where /proc/cpuinfo is absent."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            return parse_cpuinfo(f.read())
    except OSError:
        return {}


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else platform.processor()."""
    return _cpuinfo().get("model name") or platform.processor() or platform.machine() or "unknown"


def cpu_id(info: dict[str, str] | None = None) -> str | None:
    """ "family F model M" from /proc/cpuinfo (what tells CPU generations apart), else None."""
    info = _cpuinfo() if info is None else info
    if "cpu family" in info and "model" in info:
        return f"family {info['cpu family']} model {info['model']}"
    return None


def cpu_isa(info: dict[str, str] | None = None) -> list[str]:
    """Which of ISA_FLAGS this CPU has (empty where /proc/cpuinfo is absent)."""
    info = _cpuinfo() if info is None else info
    flags = set(info.get("flags", "").split())
    return [f for f in ISA_FLAGS if f in flags]


def cpu_text(m: dict) -> str:
    """A machine_info() dict's CPU as one phrase: 'AMD EPYC (family 26 model 2; avx2 avx512f)'.
    Records written before cpu_id existed give the model name alone."""
    detail = "; ".join(x for x in (m.get("cpu_id"), " ".join(m.get("cpu_isa") or []) or None) if x)
    return f"{m.get('cpu_model')} ({detail})" if detail else str(m.get("cpu_model"))


def machine_info() -> dict[str, object]:
    """cpu_model, cpu_id (family and model numbers), cpu_isa (the vector extensions of
    ISA_FLAGS it has), cores, torch_threads and gpu (name or null) of this process's machine, its
    host name, the Slurm job it runs in (null outside Slurm), and OpenMP's spin count (set by
    `import gazebench` unless the user set it: it moves throughput with env workers)."""
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {
        "cpu_model": cpu_model(),
        "cpu_id": cpu_id(),
        "cpu_isa": cpu_isa(),
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "gpu": gpu,
        "host": socket.gethostname(),
        "slurm_job_id": os.environ.get("SLURM_JOB_ID"),
        "gomp_spincount": os.environ.get("GOMP_SPINCOUNT"),
    }


def machine_line(m: dict | None = None) -> str:
    """A machine_info() dict (this machine's by default) as one line: CPU, cores, threads, GPU."""
    m = machine_info() if m is None else m
    gpu = f", GPU {m['gpu']}" if m.get("gpu") else ""
    return f"{cpu_text(m)}, {m.get('cores')} cores, {m.get('torch_threads')} torch threads{gpu}"
