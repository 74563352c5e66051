# torchvision resnet18. weights: null (random init), imagenet (torchvision's default weights, from
# torch's hub cache or a download), a torchvision name such as IMAGENET1K_V1, or a local
# state-dict file. frozen: true keeps it fixed under PPO (Peek-a-bot; models/frozen.py).
_target_: gazebench.models.backbones.ResNetBackbone
_partial_: true
arch: resnet18
weights: null
frozen: false
