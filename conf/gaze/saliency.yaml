# Bottom-up Itti-Koch saliency computed from the frame.
_target_: gazebench.gaze.provider.SaliencyGaze   # its class: GazeSource.from_config builds it
source: saliency
