# torchvision ViT-B/16, its class token (768). env.resolution must be a multiple of 16 (224 as
# pretrained; other sizes interpolate the position embedding). No conv1 surgery and no feature
# map: fusion=channel and fusion=bottleneck refuse it. weights: null | imagenet | a file.
_target_: gazebench.models.backbones.ViTBackbone
_partial_: true
arch: vit_b_16
weights: null
frozen: false
