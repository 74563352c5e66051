# The seed's gaze model (gazebench/gaze/models.py): a ResNet18 backbone, a regression head,
# a sigmoid heatmap. The seed used 224 x 224 (env.resolution=224).
_target_: gazebench.gaze.models.ResNetHeatmap
resolution: ${dataset.resolution}
weights: null             # null (random init, offline) | a torchvision name such as IMAGENET1K_V1 | a state-dict file
out_resolution: null      # null = the input's size
decoder: plain            # plain (the seed's: stride 8) | unet (laterals from the stride-16, 8, 4 maps; ends at stride 4)
prior: none               # none | learned | gated: mix in a learned image-independent map (a centre bias); gated: its weight per image
name: resnet_heatmap
default_loss: mse
