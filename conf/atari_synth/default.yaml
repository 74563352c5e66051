# Synthetic Atari-HEAD demonstrations from scripted ALE players, in the real on-disk format
# (gazebench/gaze/data/atari_synth.py). They stand in for human data. The defaults make a set
# the difficulty head can learn from: Breakout's 6 x 500 decisions hold about 7 % hard states,
# so the training chains (about 2,500 frames) hold well over 100 of them.
game: Breakout            # Breakout | MsPacman
trials: 6                 # trial 2 continues trial 1 (a load_trial chain); the others stand alone
frames: 500               # decisions per trial
frameskip: 4
repeat_action_probability: 0.0
as_zip: false             # write <game>.zip instead of the <game>/ folder
overwrite: false          # replace an existing <game>/ or <game>.zip in the output folder
