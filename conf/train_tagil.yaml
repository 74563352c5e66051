# gazebench train-tagil: behavioural cloning from Atari-HEAD-format demonstrations.
#   gazebench train-tagil                                   # imitation=bc on synthetic Breakout
#   gazebench train-tagil imitation=tagil gaze.checkpoint=<train-gaze run> dataset.root=<Atari-HEAD> dataset.game=breakout
# The demonstrations are the `dataset:` group train-gaze reads (conf/dataset/atari_head.yaml).
defaults:
  - _self_
  - hydra: default
  - paths: default
  - dataset: atari_head
  - demos: atari_head      # deprecated spelling of dataset.* (conf/demos/atari_head.yaml)
  - imitation: bc         # bc | agil | tagil (conf/imitation/; policy= is the old spelling)
  - train: default         # device, threads, checkpoints kept, logging (every trainer's)
  - experiment: null
  - debug: none            # none | tiny
  - optional debug/train_tagil@_global_: ${debug}   # conf/debug/train_tagil/<debug>.yaml
  - optional local: default

task_name: train-tagil
name: ${imitation.name}
seed: 0
# A previous run dir (or checkpoint file) to continue; the config must match that run's,
# except bc.epochs (to extend it), checkpointing, logging, threads and eval.
resume: null
gaze:
  # The frozen gaze net of imitation=agil|tagil: a gaze.pt, a train-gaze run dir, or `auto` (the
  # newest train-gaze run). tagil needs a T-Gaze one (gaze_model=tgaze: it has the difficulty head).
  checkpoint: null
bc:
  epochs: 30
  batch_size: 64
  optimizer:
    _target_: torch.optim.Adam
    _partial_: true
    lr: 1.0e-4
  # Early stopping: stop after `patience` epochs in which the validation `monitor` (loss:
  # cross-entropy, lower is better | accuracy) has not improved on the best by more than
  # min_delta; the best epoch's weights are the result (evaluated, rolled out, and recorded in
  # summary.json with best_epoch and stopped_epoch). patience: null trains all `epochs`, still
  # keeping the best epoch. experiment=tagil_paper (the tagil ablation's cells) sets the
  # paper's: loss, patience 40.
  monitor: accuracy         # loss | accuracy
  patience: 5               # epochs without improvement; null: no early stopping
  min_delta: 0.0
  checkpoint_every_epochs: 1
  # The frozen gaze net (agil, tagil) is run once over the train and val rows and its masks and
  # P(hard) are reused every epoch (the same numbers, about 3x faster epochs on a CPU).
  # auto: when they fit in 2 GiB (a full Atari-HEAD game at 84 px does not, and is computed
  # per batch) | true | false.
  cache_gaze: auto
eval:
  rollouts: 0               # N > 0: game score of the cloned policy over N ALE episodes
  max_steps: 27000          # decisions per episode (108k frames at frameskip 4)
  frameskip: 4
  repeat_action_probability: 0.25   # sticky actions, the ALE v5 protocol (Machado et al. 2018)
  policy_mode: sample       # sample | greedy
