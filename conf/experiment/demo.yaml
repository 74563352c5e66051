# @package _global_
# `make demo`: the seed's pipeline on CPU in a few minutes (train-gaze, then train-ppo with
# weighted fusion of that gaze model, then eval). Shared by both commands: each reads its keys.
name: demo
env:
  resolution: 64
  num_envs: 4
  max_steps: 100
dataset:
  generate:
    n: 240
gaze_train:
  epochs: 4
train:
  total_frames: 16384
  checkpoint_every_updates: 8
