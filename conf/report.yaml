# gazebench report DIR: one table (and learning curves) of every finished run under DIR.
defaults:
  - _self_
  - hydra: default
  - paths: default
  - debug: none            # none | tiny
  - optional local: default

task_name: report
name: report
seed: 0
dir: ???                  # a runs dir, a command's dir, or a sweep/ablation dir
# More ablate dirs of dir's grid run at other seeds (`gazebench ablate ... seed=6`), tabled with
# it: pool=[runs/ablate/X]. Only ablation.seeds, seed and the grid may differ, the grid only to a
# subset of dir's cells (more seeds for some cells); a cell's seed may not repeat.
pool: []
# An ablate dir's comparisons: null = its preset's; a list replaces the main study's `compare:`,
# e.g. an interaction on runs made before the preset had it:
# compare='[{factor: fusion, a: weighted, b: none, by: env.complexity, by_a: complex, by_b: simple}]'
compare: null
# Final metrics shown as columns (when a run has them); the curves plot `curve` over steps.
columns: [train/success_rate, train/spl, train/episode_reward, eval/success_rate, eval/spl, eval/accuracy, eval/iou@0.3]
curve: train/episode_reward
