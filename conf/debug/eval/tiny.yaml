# @package _global_
# eval at debug=tiny: 3 episodes in train-ppo's tiny env (eval's env.* overrides the
# checkpoint's env, or env_defaults for the baselines).
episodes: 3
env:
  resolution: 32
  num_envs: 2
  workers: 1
  max_steps: 40
