# @package _global_
# train-tagil at debug=tiny: 2 epochs of batch 16 on 3 synthetic trials of 40 decisions; ALE
# rollouts (eval.rollouts > 0) of 20 decisions.
train:
  threads: 1
bc:
  epochs: 2
  batch_size: 16
eval:
  max_steps: 20
dataset:
  threads: 1
  synth:
    trials: 3
    frames: 40
