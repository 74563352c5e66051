# RGB + gaze as a 4-channel input; conv1's gaze channel starts as a copy of its red weights.
_target_: gazebench.models.fusion.ChannelFusion
_partial_: true
