# torchvision ResNet18. weights: null (random init), a torchvision name such as IMAGENET1K_V1
# (needs torchvision's cache or the network), or a local state-dict file.
_target_: gazebench.models.backbones.ResNetBackbone
_partial_: true
arch: resnet18
weights: null
freeze: false
