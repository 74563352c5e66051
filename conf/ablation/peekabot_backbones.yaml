# Peek-a-bot's Table 2 design on KitchenSearch: frozen feature backbones x obstacles x
# background, PPO with memory on their features (experiment=peekabot). The metric is the
# average episode length (lower is better). The paper averages 35.7 over its four scenario
# configs for SwinV2, its best feature backbone, and 31.0 for YOLOv8m, its best overall (a
# detector); its per-cell figures are not reproduced here. DINO's and SwAV's nets take the
# authors' weight files: add them with `ablation.grid.backbone=[...,dino_vits16]` and a weights
# file in conf/local/.
# The box observations run first, as their own study (`boxes`), on the frames the paper gives
# detectors (1024 x 128 at FOV 90; feature extractors get 224 x 224 at FOV 30): a frozen
# torchvision detector (COCO weights; YOLOv8 is not in torchvision) and oracle_boxes, the
# boxes of the env's own segmentation, which no detector can beat. Its `blindness` column is
# the share of steps with no box at all, the failure mode the paper names for detectors.
#   gazebench ablate ablation=peekabot_backbones
#   gazebench ablate ablation=peekabot_backbones "ablation.base=['experiment=peekabot_short']" \
#     "ablation.studies.boxes.base=['experiment=peekabot_short','backbone.weights=COCO_V1',\
#       'env.width=256','env.height=32','env.fov_deg=90']"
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
studies:
  boxes:
    command: train-ppo
    base:
      - experiment=peekabot
      - backbone.weights=COCO_V1   # torchvision's COCO weights (oracle_boxes has none)
      - env.width=1024
      - env.height=128
      - env.fov_deg=90
    grid:
      backbone: [fasterrcnn_mobilenet_v3, oracle_boxes]
      env.obstacles: [true, false]
      env.background: [textured, plain]
    eval_episodes: 20
    metrics:
      episode_length: eval/episode_length
      success_rate: eval/success_rate
      blindness: eval/blindness
    compare:
      - {factor: backbone, a: fasterrcnn_mobilenet_v3, b: oracle_boxes, metric: episode_length}
