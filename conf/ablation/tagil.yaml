# TAGIL's comparison. First the gaze nets (Table 1): gaze IoU@0.3 of AGIL's gaze net vs
# T-Gaze. Then BC vs AGIL vs TAGIL over `seeds` runs (Table 2): validation action accuracy
# as mean ± std and Welch's t-test of TAGIL vs AGIL. agil and tagil cells use the T-Gaze run
# of the same seed as their frozen gaze net. Demonstrations: demos.root (null = synthetic).
name: tagil
command: train-tagil
kind: grid
base: []
grid:
  policy: [bc, agil, tagil]
seeds: 10
eval_episodes: 0
metrics:
  accuracy: eval/accuracy
ttest:
  factor: policy
  a: tagil
  b: agil
  metric: accuracy
checkpoint_from:          # where the agil/tagil cells' gaze.checkpoint comes from
  key: gaze.checkpoint
  study: gaze
  cell: {model: tgaze}
studies:
  gaze:
    command: train-gaze
    base: [dataset=atari_head]
    grid:
      model: [agil, tgaze]
    metrics:
      iou: eval/iou@0.3
      kl: eval/kl
      cc: eval/cc
