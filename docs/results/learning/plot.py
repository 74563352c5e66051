"""Redraw success_100k.png from data/runs.json (the runs of this page's first table).

    .venv/bin/python docs/results/learning/plot.py
"""

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).parent
runs = json.loads((HERE / "data" / "runs.json").read_text())
fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
for v in runs.values():
    xs, ys = zip(*v["train_success_curve"], strict=True)
    ax[0].plot(xs, ys, label=v["label"], lw=1.2)
ax[0].set_xlabel("frames")
ax[0].set_ylabel("train success (last 100 episodes)")
ax[0].set_title("train episodes (curriculum starts are easier)", fontsize=9)
ax[0].grid(alpha=0.3)
ax[0].legend(fontsize=7)
names = list(runs)
ax[1].barh(range(len(names)), [runs[k]["eval"]["eval/success_rate"] for k in names])
base = next(v["eval"] for v in runs.values() if "eval_random/success_rate" in v["eval"])
ax[1].axvline(base["eval_random/success_rate"], color="tab:red", ls="--", label="uniform random")
ax[1].axvline(base["eval_oracle/success_rate"], color="tab:green", ls="--", label="greedy oracle")
ax[1].axvline(0.5, color="grey", ls=":")
ax[1].set_yticks(range(len(names)), [runs[k]["label"] for k in names], fontsize=7)
ax[1].invert_yaxis()
ax[1].set_xlim(0, 1.05)
ax[1].set_xlabel("held-out success, 50 test episodes (eval seed 0, 4 eval envs)")
ax[1].legend(fontsize=7)
fig.tight_layout()
fig.savefig(HERE / "success_100k.png", dpi=110)
