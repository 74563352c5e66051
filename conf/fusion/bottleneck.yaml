# Cross-attention: queries from a light gaze encoder, keys/values from the RGB feature map.
_target_: gazebench.models.fusion.BottleneckFusion
_partial_: true
gaze_channels: 32
attn_dim: 64
num_heads: 1
out_dim: 256
positional: true
