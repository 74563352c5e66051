# @package _global_
# train-tagil as the TAGIL paper trains its policies: up to 1000 epochs, stopped when the
# validation loss has not improved for 40 epochs, the best epoch's weights kept (Keras'
# EarlyStopping(monitor="val_loss", patience=40, restore_best_weights=True) in the TAGIL code).
# The tagil ablation's cells use it; debug=tiny still shrinks a run (it comes later).
bc:
  epochs: 1000
  monitor: loss
  patience: 40
# The game score of each cloned policy: mean over 10 ALE episodes (the paper reports none).
eval:
  rollouts: 10
