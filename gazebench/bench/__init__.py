"""Benchmarks, in one home. `gazebench bench env|ppo|gaze|frozen|data|all` (`suites.py`)
prints ratios against references measured in the same run; the studies behind a figure are
modules run with `python -m`:

- `python -m gazebench.bench.gaze_cost`: where weighted fusion's gaze cost goes;
- `python -m gazebench.bench.ablate_jobs`: whether 2 jobs x 1 thread beat 1 x 2 for `ablate`;
- `python -m gazebench.bench.gpu_share`: a CUDA run's frames/s and GPU busy share
  (`make device-check`).
"""

from gazebench.bench.suites import GROUP_CHOICES, SUITES, run, validate

__all__ = ["GROUP_CHOICES", "SUITES", "run", "validate"]
