# A gaze processor (conv 1->16->32, 1x1 -> 3, sigmoid) gives per-pixel weights on the RGB input.
_target_: gazebench.models.fusion.WeightedFusion
_partial_: true
processor_channels: [16, 32]
