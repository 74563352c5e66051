# Demonstrations in the Atari-HEAD on-disk format (Zhang et al. 2020), read by
# gazebench.gaze.data.atari_head and preprocessed once into a cache.
# root: a folder with meta_data.csv and <game>/ or <game>.zip, as downloaded. null: write a
# synthetic set with the scripted ALE demonstrator (it stands in for the human players; only
# for games that have one: Breakout, MsPacman) under cache_dir, and train on that.
root: null
game: Breakout
on_error: raise           # raise | skip: a malformed label row or frame stops the run, or is counted
# Share of trials held out for validation, as whole load_trial chains (a chain is one game).
val_fraction: 0.2
# The split does not follow `seed`, so runs with different seeds are compared on one split.
split_seed: 0
resolution: 84            # frames are resized to resolution x resolution grayscale (>= 36)
frame_stack: 4
flow_mode: dxdy           # dxdy | magnitude: must give the channels the T-Gaze net reads
cache_dir: ${paths.runs_dir}/cache
threads: 2                # preprocessing threads (speed only)
synthetic:                # used when root is null
  trials: 6               # >= 3: the first two form one load_trial chain; val needs another
  frames: 500             # decisions per trial
  frameskip: 4
  seed: 0
