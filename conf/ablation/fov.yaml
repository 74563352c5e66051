# Backbone choice x field of view (the design card's "backbone choices and FOV ablations").
name: fov
command: train-ppo
kind: grid
base:
  - experiment=ablation_short
grid:
  env.fov_deg: [30, 60, 90]
  backbone: [nature_cnn, resnet18]
seeds: 3
eval_episodes: 20
metrics:
  success_rate: eval/success_rate
  spl: eval/spl
  episode_length: eval/episode_length
compare:                  # Welch t-test + bootstrap CI of the difference, Holm-corrected
  - {factor: env.fov_deg, a: 90, b: 30}
  - {factor: backbone, a: resnet18, b: nature_cnn}
