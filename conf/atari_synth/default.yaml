# Synthetic Atari-HEAD demonstrations from scripted ALE players, in the real on-disk format
# (gazebench/gaze/data/atari_synth.py). They stand in for human data.
game: Breakout            # Breakout | MsPacman
trials: 3                 # trial 2 continues trial 1 (a load_trial chain)
frames: 300               # decisions per trial
frameskip: 4
repeat_action_probability: 0.0
as_zip: false             # write <game>.zip instead of the <game>/ folder
overwrite: false          # replace an existing <game>/ or <game>.zip in the output folder
