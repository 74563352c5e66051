# ResNet50 with SwAV's self-supervised weights (Caron et al. 2020), from the authors' file:
# download https://dl.fbaipublicfiles.com/deepcluster/swav_800ep_pretrain.pth.tar and pass
# backbone.weights=<that file> (its module. prefix and projection head are handled).
_target_: gazebench.models.backbones.SwAVResNet50
_partial_: true
arch: resnet50
weights: null
frozen: false
