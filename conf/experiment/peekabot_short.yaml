# @package _global_
# Peek-a-bot's agent (experiment=peekabot) sized for 2 CPU cores: a frozen ResNet18 at 80 x 80
# (a multiple of 16, for the ViTs of peekabot_backbones),
# 30k frames (the ablation presets' short budget). Its weights are random unless you give them
# (backbone.weights=imagenet with the file in torch's hub cache, or a state-dict file): random
# frozen features are a baseline, not Peek-a-bot's setting.
defaults:
  - override /reward: peekabot
  - override /backbone: resnet18
name: peekabot_short
backbone:
  frozen: true
env:
  resolution: 80
  fov_deg: 30
  curriculum_frames: 24000
policy:
  hidden_sizes: [128]
  critic_hidden_sizes: null
  memory: lstm
  memory_size: 128
algo:
  value_loss: l1
  advantage_norm: minibatch
train:
  total_frames: 30000
