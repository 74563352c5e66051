# Synthetic Atari-HEAD demonstrations from scripted ALE players, in the real on-disk format
# (gazebench/gaze/data/atari_synth.py). They stand in for human data. The defaults make a set
# the difficulty head can learn from: over 100 hard states in the training chains (Breakout's
# 6 x 500 decisions hold about 7 % hard states, 185 of its 2,500 training frames; MsPacman's
# demonstrator meets fewer, so it plays 800 decisions a trial: 190 of 4,005 training frames).
game: Breakout            # Breakout | MsPacman
trials: 6                 # trial 2 continues trial 1 (a load_trial chain); the others stand alone
frames: null              # decisions per trial; null: the game's default (Breakout 500, MsPacman 800)
frameskip: 4
repeat_action_probability: 0.0
as_zip: false             # write <game>.zip instead of the <game>/ folder
overwrite: false          # replace an existing <game>/ or <game>.zip in the output folder
