# @package _global_
# `make demo`: the seed's pipeline on CPU in a few minutes (train-gaze, then train-ppo with
# weighted fusion of that gaze model, then eval beside random and the oracle). Shared by both
# commands: each reads its keys. The search task is made easier so that a few minutes of
# training can show learning: starts within 2 m (geodesic) of a success cell, 50-step
# episodes; eval prints that it is the easier task.
name: demo
env:
  resolution: 64
  max_steps: 50
  start_max_geodesic_m: 2.0
  curriculum_start_m: 0.5
  curriculum_frames: 8000
algo:
  rollout_steps: 32
dataset:
  generate:
    n: 240
gaze_train:
  epochs: 4
train:
  total_frames: 20480
  checkpoint_every_updates: 8
