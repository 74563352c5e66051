# No gaze: the backbone sees only RGB.
_target_: gazebench.models.fusion.NoFusion
_partial_: true
