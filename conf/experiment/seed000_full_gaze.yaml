# @package _global_
# The gaze model of experiment=seed000_full: the seed's ResNet18 heatmap model at 224 x 224,
# trained on a kitchen-gaze set written first (see conf/kitchen_gaze/default.yaml).
defaults:
  - override /gaze_model: resnet_heatmap
name: seed000_full_gaze
env:
  resolution: 224
train:
  device: auto
dataset:
  generate:
    # 1,000 views of 100 kitchens, train-gaze's default before the sixteenth session: its
    # 64,000 views at 224 px would be about 15 GB of images and observer maps.
    n: 1000
    layouts: 100
