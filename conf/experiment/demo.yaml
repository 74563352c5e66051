# @package _global_
# `make demo`: the seed's pipeline on CPU in a few minutes (train-gaze, then train-ppo with
# weighted fusion of that gaze model, then eval beside random and the oracle). Shared by both
# commands: each reads its keys. The search task is made easier so that a few minutes of
# training can show learning: starts within 2 m (geodesic) of a success cell, 50-step
# episodes; eval prints that it is the easier task. The curriculum widens training starts
# from 1 m to those 2 m over the whole run (at 64 px with a 0.5 m / 8k-frame curriculum the
# demo scored 0.20 against random's 0.14; this setting 0.42: docs/results/learning).
# 64 px, not the default 84: the same 0.42 as at 84 px on the same episodes, in 3.8 min
# instead of about 8 on 2 cores (rendering and the CNN cost ~(84/64)^2 = 1.7x less).
name: demo
env:
  resolution: 64
  max_steps: 50
  start_max_geodesic_m: 2.0
  curriculum_start_m: 1.0
  curriculum_frames: 20480
algo:
  rollout_steps: 32
dataset:
  generate:
    n: 240
    # 8 kitchens, not train-gaze's 100: with 192 training views and 4 epochs the demo's model
    # scores AUC-Judd 0.735 / CC 0.393 with 8 and 0.708 / 0.322 with 100 (2 views a kitchen),
    # each on its own held-out kitchens
    layouts: 8
gaze_train:
  epochs: 4
  lr_schedule: constant
# The demo's gaze model keeps the kl loss and constant lr of before: with train-gaze's default nll its 4 epochs
# on 192 views score the same (AUC-Judd 0.730 vs 0.734, CC 0.386 vs 0.393), but the PPO run
# on it scored 0.32 against kl's 0.66 on the same 50 episodes (one seed each, Zen 5 EPYC; not
# a measured difference between the losses, and the demo must show learning).
loss: kl
# ... and its network: FastHeatmap of width 16 at stride 4 without the learned prior, as the demo's
# committed figures were made (train-gaze's default since the seventeenth session is width 24 at
# stride 2 with the prior, for AUC-Judd on 64,000 views; 192 views teach none of it).
gaze_model:
  width: 16
  decoder_stride: 4
  prior: none
train:
  total_frames: 20480
  checkpoint_every_updates: 8
