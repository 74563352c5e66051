# Atari-HEAD (gazebench/gaze/data/atari_head.py), read by train-gaze (gaze_model=agil|tgaze) and
# train-tagil alike: meta_data.csv and <game>/ or <game>.zip as downloaded (a partial download
# loads the trials present). Preprocessed once into a cache (frames, flow, saliency, gaze maps,
# reaction times).
defaults:
  - /atari_synth@synth: default
  - _self_

name: atari_head
root: null                # null: a synthetic set (see `synth`), written once under cache_dir
game: Breakout            # any spelling (breakout, ms_pacman, MsPacman), read as ALE names it
on_error: raise           # raise | skip (count malformed rows and missing frames, warn)
# Share of trials in val, as whole load_trial chains (a chain is one continued game). The split
# follows split_seed, not seed, so gaze nets and policies of every seed share one split.
val_fraction: 0.2
split_seed: 0
resolution: 84            # frames resized to resolution x resolution grayscale (>= 36)
frame_stack: ${oc.select:gaze_model.in_frames,4}
flow_mode: dxdy           # dxdy | magnitude
gaze_sigma_px: null       # null = one visual degree, as in AGIL
hard_threshold_ms: 60.0   # reaction time above which a state is hard (TAGIL)
threads: 2                # preprocessing threads (speed only)
cache_dir: ${paths.runs_dir}/cache
synth:                    # the synthetic set's keys (conf/atari_synth/default.yaml)
  game: ${dataset.game}
  seed: 0                 # the data's seed; runs of every seed train on the same set
