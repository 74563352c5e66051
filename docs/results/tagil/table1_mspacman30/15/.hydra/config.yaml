task_name: train-gaze
name: ${gaze_model.name}
seed: 5
resume: null
loss: ${gaze_model.default_loss}
smote: ${oc.select:gaze_model.default_smote,none}
gaze_train:
  epochs: ${oc.select:gaze_model.default_epochs,10}
  batch_size: 32
  lr: 0.001
  lr_schedule: ${oc.select:gaze_model.default_lr_schedule,constant}
  weight_decay: 0.0
  hflip: false
  shift: 0
  images: 4
difficulty:
  kl_weight: 0.3
  focal_weight: 0.7
  focal_alpha: null
  focal_gamma: 2.0
  weight_decay: 0.0001
  smote_increase: 10
  smote_k_neighbors: 5
  min_predicted_hard_ratio: null
paths:
  runs_dir: /work/exp-runs/mspac_t30
  output_dir: /work/exp-runs/mspac_t30/ablate/2026-12-24_22-27-33_tagil/15
env:
  num_envs: 16
  workers: 1
  double_buffer: false
  main_envs: auto
  resolution: 84
  width: null
  height: null
  fov_deg: 90
  complexity: simple
  target: microwave
  obstacles: false
  background: plain
  actions: full
  stop_action: false
  grid_m: 0.25
  max_steps: 200
  done_on_success: true
  split: train
  layout_seed: null
  success_distance_m: 1.5
  success_visible_fraction: 0.05
  start_max_geodesic_m: null
  curriculum_start_m: 1.0
  curriculum_frames: 80000
gaze_model:
  _target_: gazebench.gaze.models.TGaze
  in_frames: 4
  flow_channels: 2
  saliency_channels: 1
  difficulty_grid: 7
  difficulty_hidden:
  - 128
  - 64
  dropout: 0.3
  encoder_dropout: 0.0
  name: tgaze
  default_loss: kl
  default_smote: temporal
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
train:
  device: cpu
  threads: 1
  keep_checkpoints: 3
  tensorboard: true
