task_name: ablate
name: ${ablation.name}
seed: 0
overrides:
- dataset.game=MsPacman
- dataset.synth.trials=30
resume: null
ablate:
  jobs: 2
  order: seeds
  studies:
  - gaze
  threads: null
  launcher: local
  slurm:
    partition: null
    timeout_min: 720
    cpus_per_task: 2
    mem_gb: null
    additional: {}
  estimate: true
  ci: 0.95
  bootstrap_reps: 2000
  curves: null
paths:
  runs_dir: /work/exp-runs/mspac_t30
  output_dir: ${hydra:runtime.output_dir}
ablation:
  name: tagil
  command: train-tagil
  kind: grid
  base:
  - experiment=tagil_paper
  grid:
    imitation:
    - bc
    - agil
    - tagil
  seeds: 10
  eval_episodes: 0
  metrics:
    accuracy: eval/accuracy
    score: eval/score_mean
  ttest:
    factor: imitation
    a: tagil
    b: agil
    metric: accuracy
  checkpoint_from:
    key: gaze.checkpoint
    study: gaze
    factor: imitation
    cells:
      agil:
        gaze_model: agil
      tagil:
        gaze_model: tgaze
  studies:
    gaze:
      command: train-gaze
      base:
      - dataset=atari_head
      grid:
        gaze_model:
        - agil
        - tgaze
      metrics:
        iou_tagil: eval/iou_tagil
        iou@0.3: eval/iou@0.3
        kl: eval/kl
        cc: eval/cc
        hard_recall: eval/hard_recall
        hard_auc: eval/hard_auc
        predicted_hard: eval/predicted_hard_fraction
        true_hard: eval/hard_fraction
      compare:
      - factor: gaze_model
        a: tgaze
        b: agil
        metric: iou_tagil
      - factor: gaze_model
        a: tgaze
        b: agil
        metric: kl
