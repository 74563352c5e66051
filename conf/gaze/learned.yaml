# A train-gaze checkpoint: a run dir, a gaze.pt file, or `auto` (the newest train-gaze run).
_target_: gazebench.gaze.provider.LearnedGaze   # its class: GazeSource.from_config builds it
source: learned
checkpoint: auto
