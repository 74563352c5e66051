# @package _global_
# The seed's own training defaults, which gazebench's defaults changed (docs/results/learning):
# 4 envs x 128 steps, the reward at its original magnitudes, no start-distance curriculum, a
# constant learning rate.
#   gazebench train ppo experiment=seed000_defaults
name: seed000_defaults
env:
  num_envs: 4
  curriculum_start_m: null
algo:
  rollout_steps: 128
  lr:
    kind: constant
reward:
  scale: 1.0
