# Any timm model (the optional extra: pip install 'gazebench[timm]'):
#   gazebench train ppo backbone=timm:convnext_small backbone.weights=imagenet backbone.frozen=true
# (the same as backbone=timm backbone.name=convnext_small). weights: null | imagenet (timm's,
# from the Hugging Face cache or a download) | a local state-dict file.
_target_: gazebench.models.backbones.timm_nets.TimmBackbone
_partial_: true
name: null
weights: null
frozen: false
