"""What machine a figure was measured on: CPU model, cores, torch threads, GPU.

Machines of one kind differ in CPU model, so every throughput figure is printed and stored
beside this description.
"""

from __future__ import annotations

import os
import platform
import socket
from functools import lru_cache

import torch


@lru_cache(maxsize=1)
def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else platform.processor()."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine_info() -> dict[str, object]:
    """cpu_model, cores, torch_threads and gpu (name or null) of this process's machine, its
    host name, the Slurm job it runs in (null outside Slurm), and OpenMP's spin count (set by
    `import gazebench` unless the user set it: it moves throughput with env workers)."""
    gpu = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    return {
        "cpu_model": cpu_model(),
        "cores": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "gpu": gpu,
        "host": socket.gethostname(),
        "slurm_job_id": os.environ.get("SLURM_JOB_ID"),
        "gomp_spincount": os.environ.get("GOMP_SPINCOUNT"),
    }


def machine_line() -> str:
    m = machine_info()
    gpu = f", GPU {m['gpu']}" if m["gpu"] else ""
    return f"{m['cpu_model']}, {m['cores']} cores, {m['torch_threads']} torch threads{gpu}"
