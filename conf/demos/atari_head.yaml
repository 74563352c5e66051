# Deprecated: train-tagil reads its demonstrations from `dataset:` (conf/dataset/atari_head.yaml),
# as train-gaze does. A value set here (demos.root=..., demos.game=..., demos.synthetic.frames=...)
# is copied to dataset.* (synthetic -> synth) with a deprecation warning.
root: null
game: null
on_error: null
val_fraction: null
split_seed: null
resolution: null
frame_stack: null
flow_mode: null
cache_dir: null
threads: null
synthetic:
  trials: null
  frames: null
  frameskip: null
  seed: null
