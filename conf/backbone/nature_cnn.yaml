# The DQN/PPO Atari encoder, the CPU default. Shapes come from the env (_partial_).
_target_: gazebench.models.backbones.NatureCNN
_partial_: true
out_dim: 512
frozen: false             # true: a fixed feature extractor under PPO (models/frozen.py)
