#!/usr/bin/env bash
# The GPU check of the gaze issue: train the seed's full-size setting (experiment=seed000_full:
# 224 x 224 frames, ResNet18 backbone, weighted fusion of a ResNet18 gaze model) for a few
# thousand frames on a CUDA device and print its PPO frames/s. Then, through
# `python -m gazebench.bench.gpu_share`, the same setting's frames/s and GPU busy share with env
# workers on every CPU core (lock-step, and double-buffered: half the envs render while the
# policy runs on the other half), and with the backbone frozen (Peek-a-bot). Nothing in the
# tests needs it.
#
#   scripts/device_check.sh [frames]        (default 4096; `make device-check` runs it)
#
# GAZEBENCH names the command (default: gazebench on PATH). Exits 2 with one line where
# there is no CUDA device.
set -euo pipefail
frames=${1:-4096}
gb=${GAZEBENCH:-gazebench}
py=$(dirname "$(command -v "$gb")")/python
[ -x "$py" ] || py=python3
if ! "$py" -c "import sys, torch; sys.exit(0 if torch.cuda.is_available() else 1)"; then
    echo "device-check: this machine has no CUDA device (torch.cuda.is_available() is False)" >&2
    exit 2
fi
"$py" -c "import torch; print('device-check:', torch.cuda.get_device_name(0), 'torch', torch.__version__)"
gaze=$("$gb" train-gaze experiment=seed000_full_gaze dataset.generate.n=256 gaze_train.epochs=2 \
    train.tensorboard=false | tail -n 1)
ppo=$("$gb" train-ppo experiment=seed000_full "gaze.checkpoint=${gaze#run_dir=}" \
    "train.total_frames=$frames" train.progress=false train.tensorboard=false | tail -n 1)
"$py" - "${gaze#run_dir=}" "${ppo#run_dir=}" <<'PY'
import json, statistics, sys
from pathlib import Path

gaze, ppo = (Path(p) for p in sys.argv[1:3])
rows = [json.loads(line) for line in (ppo / "metrics.jsonl").read_text().splitlines()]
fps = [r["time/fps"] for r in rows if "time/fps" in r]
steady = fps[1:] or fps  # the first update pays for cuDNN autotuning and allocation
g = json.loads((gaze / "summary.json").read_text())
print(f"device-check: train-gaze resnet_heatmap 224px: {g['metrics'].get('time/samples_per_s', float('nan')):.1f} samples/s")
print(f"device-check: train-ppo seed000_full: {statistics.median(steady):.1f} frames/s "
      f"(median of {len(steady)} updates after the first; {ppo})")
PY

# Env workers on all cores: the largest divisor of the config's 8 envs up to the core count
# (lock-step), and half as many workers with 2 envs each (double-buffered).
cores=$(nproc)
w=1
for d in 1 2 4 8; do [ "$d" -le "$cores" ] && w=$d; done
wdb=$(( w > 1 ? w / 2 : 1 ))
g="gaze.checkpoint=${gaze#run_dir=}"
for variant in \
    "env.workers=$w env.double_buffer=false" \
    "env.workers=$wdb env.double_buffer=true" \
    "env.workers=$w env.double_buffer=false backbone.frozen=true"; do
    # shellcheck disable=SC2086  # the variant is several overrides
    "$py" -m gazebench.bench.gpu_share --frames "$frames" experiment=seed000_full "$g" $variant
done
