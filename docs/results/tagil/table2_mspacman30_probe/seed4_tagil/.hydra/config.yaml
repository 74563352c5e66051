task_name: train-tagil
name: ${imitation.name}
seed: 4
resume: null
gaze:
  checkpoint: /work/exp-runs/mspac_t30/ablate/2026-12-24_22-27-33_tagil/14/gaze.pt
bc:
  epochs: 1000
  batch_size: 64
  optimizer:
    _target_: torch.optim.Adam
    _partial_: true
    lr: 0.0001
  monitor: loss
  patience: 40
  min_delta: 0.0
  checkpoint_every_epochs: 1
  cache_gaze: auto
eval:
  rollouts: 10
  max_steps: 27000
  frameskip: 4
  repeat_action_probability: 0.25
  policy_mode: sample
paths:
  runs_dir: /work/exp-runs/t2probe_bc
  output_dir: ${hydra:runtime.output_dir}
dataset:
  synth:
    game: ${dataset.game}
    trials: 30
    frames: null
    frameskip: 4
    repeat_action_probability: 0.0
    as_zip: false
    overwrite: false
    seed: 0
  name: atari_head
  root: null
  game: MsPacman
  on_error: raise
  val_fraction: 0.2
  split_seed: 0
  resolution: 84
  frame_stack: ${oc.select:gaze_model.in_frames,4}
  flow_mode: dxdy
  gaze_sigma_px: null
  hard_threshold_ms: 60.0
  threads: 2
  cache_dir: ${paths.runs_dir}/cache
demos:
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
imitation:
  name: tagil
  net:
    _target_: gazebench.models.bc_policy.ImitationPolicy
    _partial_: true
    gaze_stream: true
    difficulty_input: true
    hidden_dim: 512
    dropout: 0.0
  hard_weight: 2.0
train:
  device: cpu
  threads: 1
  keep_checkpoints: 3
  tensorboard: true
