# @package _global_
# bench at debug=tiny: train-ppo's tiny env and PPO, half-second timed blocks.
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
bench:
  seconds: 0.5
  frames: 256
  train_frames: 256
