# Peek-a-bot's Table 2 design on KitchenSearch: frozen feature backbones x obstacles x
# background, PPO with memory on their features (experiment=peekabot). The metric is the
# average episode length (lower is better). The paper averages 35.7 over its four scenario
# configs for SwinV2, its best feature backbone, and 31.0 for YOLOv8m, its best overall (a
# detector; detector observations are not in gazebench yet); its per-cell figures are not
# reproduced here. DINO's and SwAV's nets take the authors' weight files: add them with
# `ablation.grid.backbone=[...,dino_vits16]` and a weights file in conf/local/.
#   gazebench ablate ablation=peekabot_backbones
#   gazebench ablate ablation=peekabot_backbones "ablation.base=['experiment=peekabot_short']"
name: peekabot_backbones
command: train-ppo
kind: grid
base: [experiment=peekabot]
grid:
  backbone: [swin_v2_t, convnext_tiny, vit_b_16, resnet50, efficientnet_b0]
  env.obstacles: [true, false]
  env.background: [textured, plain]
seeds: 3
eval_episodes: 20
metrics:
  episode_length: eval/episode_length
  success_rate: eval/success_rate
compare:
  - {factor: backbone, a: swin_v2_t, b: resnet50, metric: episode_length}
