# @package _global_
# Shrinks any command to a run of seconds: 32x32 frames, 2 envs, a few hundred frames, and
# (for training commands) at least two checkpoints. Tests and CI use it.
name: tiny
env:
  resolution: 32
  num_envs: 2
  workers: 1
  max_steps: 40
algo:
  rollout_steps: 32
  minibatch_size: 32
  epochs: 2
train:
  total_frames: 256
  checkpoint_every_updates: 2
  progress: false
  threads: 1
episodes: 3
bench:
  seconds: 0.5
  frames: 256
  train_frames: 256
# train-tagil: 2 epochs of batch 16 (data: dataset.synth below, as train-gaze's Atari nets),
# ALE rollouts (eval.rollouts > 0) of 20 decisions.
bc:
  epochs: 2
  batch_size: 16
eval:
  max_steps: 20
# train-gaze: two epochs (so two per-epoch checkpoints) on a few generated images or frames.
gaze_train:
  epochs: 2
  batch_size: 8
  images: 2
dataset:
  generate:
    n: 24
    layouts: 2
  threads: 1
  synth:                  # the Atari nets and train-tagil: 3 synthetic trials of 40 decisions
    trials: 3
    frames: 40
