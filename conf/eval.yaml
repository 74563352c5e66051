# gazebench eval: run a trained policy on held-out layouts.
#   gazebench eval checkpoint=runs/train-ppo/<run> episodes=50 split=test
defaults:
  - _self_
  - hydra: default
  - paths: default
  - debug: null
  - optional local: default

task_name: eval
name: eval
seed: 0
# A train-ppo run dir (its checkpoints/latest.pt) or a checkpoint file.
checkpoint: ???
episodes: 50
split: test               # test layouts are disjoint from training ones
policy_mode: sample       # sample | greedy
video: false              # write eval.mp4: egocentric view beside the top-down trajectory
video_episodes: 2
threads: null
device: cpu               # the policy and a learned gaze model: cpu | cuda | cuda:<index> | auto
# Overrides of the trained run's env (e.g. env.complexity=complex, env.fov_deg=60).
# Keys the network depends on (resolution, actions, stop_action) must match the checkpoint.
env: {}
