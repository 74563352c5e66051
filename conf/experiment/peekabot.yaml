# @package _global_
# Peek-a-bot's agent on KitchenSearch: PPO on the features of a frozen pretrained encoder
# (SwinV2-T, its best feature backbone, ImageNet weights), 224 x 224 frames at FOV 30 (its
# feature extractors' setting), policy and critic one hidden layer of 128 each over an LSTM of
# 128, advantage normalisation, gradient-norm clipping, an L1 value loss, and its reward
# r = goal + 0.1 collision + 0.001 haste + 0.001 proximity (reward=peekabot). The weights come
# from torch's hub cache (or a download); offline, put the file the error names there. Meant
# for a GPU; `experiment=peekabot_short` is the same agent sized for 2 CPU cores.
defaults:
  - override /reward: peekabot
  - override /backbone: swin_v2_t
name: peekabot
backbone:
  weights: imagenet
  frozen: true
env:
  resolution: 224
  fov_deg: 30
policy:
  hidden_sizes: [128]
  critic_hidden_sizes: null   # the same as the policy's
  memory: lstm
  memory_size: 128
algo:
  value_loss: l1
  advantage_norm: minibatch
train:
  device: auto
