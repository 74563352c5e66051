# gazebench train-ppo: PPO on a visual env. Every group below can be swapped on the command
# line, e.g. `gazebench train ppo backbone=resnet18 env.fov_deg=60 reward=peekabot`.
defaults:
  - _self_
  - hydra: default
  - paths: default
  - env: kitchen
  - reward: gaze_search
  - backbone: nature_cnn
  - fusion: none
  - gaze: auto
  - policy: actor_critic
  - algo: ppo
  - train: ppo
  - experiment: null
  - debug: none            # none | tiny
  - optional debug/train_ppo@_global_: ${debug}   # conf/debug/train_ppo/<debug>.yaml
  - optional local: default

task_name: train-ppo
name: ppo
seed: 0
# A previous run dir (or checkpoint file) to continue; the config must match that run's.
resume: null

