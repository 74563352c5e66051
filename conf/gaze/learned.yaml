# A train-gaze checkpoint: a run dir, a gaze.pt file, or `auto` (the newest train-gaze run).
source: learned
checkpoint: auto
