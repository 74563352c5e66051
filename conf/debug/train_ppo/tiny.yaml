# @package _global_
# train-ppo at debug=tiny: 32x32 frames, 2 envs, 256 frames, at least two checkpoints.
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
