# torchvision convnext_tiny up to its pooled features. weights: null | imagenet | a torchvision name |
# a local state-dict file. frozen: true keeps it fixed under PPO (models/frozen.py).
_target_: gazebench.models.backbones.StagedBackbone
_partial_: true
arch: convnext_tiny
weights: null
frozen: false
