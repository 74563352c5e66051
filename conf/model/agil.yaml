# AGIL's gaze network (Zhang et al. 2018): stacked frames -> a spatial log-softmax over
# pixels, trained with KL (eps 1e-10) against the Atari-HEAD gaze map.
_target_: gazebench.gaze.models.AGILGazeNet
in_frames: 4
dropout: 0.0
name: agil
default_loss: kl
