# Atari-HEAD (gazebench/gaze/data/atari_head.py): meta_data.csv and <game>/ or <game>.zip as
# downloaded. Preprocessed once into a cache (frames, flow, saliency, gaze maps, reaction times).
defaults:
  - /atari_synth@synth: default
  - _self_

name: atari_head
root: null                # null: write synthetic demonstrations (see `synth`) into <run_dir>/atari_head first
game: breakout
on_error: raise           # raise | skip (count malformed rows and missing frames, warn)
val_fraction: 0.2         # share of trials in val, split by whole load_trial chains
resolution: 84
frame_stack: ${model.in_frames}
flow_mode: dxdy           # dxdy | magnitude
gaze_sigma_px: null       # null = one visual degree, as in AGIL
hard_threshold_ms: 60.0   # reaction time above which a state is hard (TAGIL)
threads: 2                # preprocessing threads
cache_dir: ${paths.runs_dir}/cache  # a generated set caches inside its run dir instead
synth:                    # the synthetic set's keys (conf/atari_synth/default.yaml)
  game: ${dataset.game}
