# BC vs AGIL vs TAGIL over `seeds` runs per game: validation action accuracy as mean ± std and
# Welch's t-test of TAGIL vs AGIL (TAGIL paper, Table 2). agil/tagil need a T-Gaze trained on
# the same game: gazebench train-gaze model=tgaze dataset=atari_head (gaze.checkpoint=auto
# takes the newest train-gaze run). Add games with `ablation.grid.demos\.game=[...]` only
# together with a matching gaze checkpoint per game.
name: tagil
command: train-tagil
kind: grid
base:
  - gaze.checkpoint=auto
grid:
  policy: [bc, agil, tagil]
  demos.game: [Breakout]
seeds: 10
eval_episodes: 0
metrics:
  accuracy: eval/accuracy
ttest:
  factor: policy
  a: tagil
  b: agil
  metric: accuracy
