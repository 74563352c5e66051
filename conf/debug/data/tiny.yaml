# @package _global_
# data at debug=tiny: the preview's and kitchen-gaze views' env at 32x32.
env:
  resolution: 32
  num_envs: 2
  workers: 1
  max_steps: 40
