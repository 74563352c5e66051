# @package _global_
# train-gaze at debug=tiny: two epochs (so two per-epoch checkpoints) on a few generated images
# (kitchen-gaze views of 32x32 frames) or Atari frames.
env:
  resolution: 32
  num_envs: 2
  workers: 1
  max_steps: 40
train:
  threads: 1
gaze_train:
  epochs: 2
  batch_size: 8
  images: 2
dataset:
  generate:
    n: 24
    layouts: 2
