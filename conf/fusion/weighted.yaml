# A gaze processor (conv 1->16->32, 1x1 -> 3, sigmoid) gives per-pixel weights on the RGB input.
# processor_stride: the processor runs on the heatmap pooled 4x and its weights are upsampled
# (the heatmap is blurred; 1/16 of the cost). Set 1 for the seed's full-resolution processor.
_target_: gazebench.models.fusion.WeightedFusion
_partial_: true
processor_channels: [16, 32]
processor_stride: 4
upsample: nearest         # nearest (block-constant; exact fast path with nature_cnn) | bilinear
