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
