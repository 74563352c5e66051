# The default: no gaze with fusion=none and no gaze reward; otherwise the learned gaze model
# (the newest train-gaze run, or gaze.checkpoint=...). gaze=none|learned|observer|saliency
# choose explicitly.
source: auto
checkpoint: auto
