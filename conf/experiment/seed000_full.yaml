# @package _global_
# The seed's full-size setting, meant for a GPU (`make device-check`): 224 x 224 frames, a
# ResNet18 policy backbone, weighted fusion of a ResNet18 gaze model (resnet_heatmap, made by
# `gazebench train-gaze experiment=seed000_full_gaze`). It also runs on CPU, slowly.
defaults:
  - override /backbone: resnet18
  - override /fusion: weighted
  - override /gaze: learned
name: seed000_full
env:
  resolution: 224
  num_envs: 8
  workers: 4              # render in 4 processes: a GPU machine has the cores
train:
  device: auto
