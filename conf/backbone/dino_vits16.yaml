# DINO's ViT-S/16 (Caron et al. 2021), its class token (384). Weights from the authors' file:
# download https://dl.fbaipublicfiles.com/dino/dino_deitsmall16_pretrain/dino_deitsmall16_pretrain.pth
# and pass backbone.weights=<that file> (null = random init). Peek-a-bot runs it frozen.
_target_: gazebench.models.backbones.DinoViT
_partial_: true
arch: dino_vits16
weights: null
frozen: false
