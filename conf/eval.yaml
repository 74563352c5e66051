# gazebench eval: run a trained policy on held-out layouts.
#   gazebench eval checkpoint=runs/train-ppo/<run> episodes=50 split=test
#   gazebench eval checkpoint=runs/train-ppo/<run> baselines=true   # beside random and the oracle
#   gazebench eval policy=random | policy=greedy_oracle             # the floor and the ceiling
defaults:
  - _self_
  - hydra: default
  - paths: default
  - env@env_defaults: kitchen   # the env of policy=random|greedy_oracle (no checkpoint)
  - policy: trained             # trained | random | greedy_oracle
  - debug: none            # none | tiny
  - optional debug/eval@_global_: ${debug}   # conf/debug/eval/<debug>.yaml
  - optional local: default

task_name: eval
name: eval
seed: 0
# A train-ppo run dir (its checkpoints/latest.pt) or a checkpoint file; policy=trained only.
checkpoint: null
# With policy=trained: also run random and greedy_oracle on the same episodes, side by side.
baselines: false
episodes: 50
# envs stepped side by side. The episodes played depend on (seed, num_envs, episodes) only,
# never on the checkpoint's training config, so policies are compared on the same episodes.
num_envs: 4
split: test               # test layouts are disjoint from training ones
policy_mode: sample       # sample | greedy (policy=trained)
video: false              # eval.mp4 of policy (not the baselines): egocentric view beside the top-down map
video_episodes: 2
threads: null
device: cpu               # the policy and a learned gaze model: cpu | cuda | cuda:<index> | auto
# Overrides of the env (e.g. env.complexity=complex, env.fov_deg=60): of the trained run's
# env, or of env_defaults without a checkpoint. Keys the network depends on (resolution,
# actions, stop_action) must match the checkpoint.
env: {}
