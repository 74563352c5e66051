# gazebench ablate ablation=<preset>: a grid (or one-factor-at-a-time) of train runs around a
# base config, with seeds, then a table of mean ± std and plots. Presets: conf/ablation/*.yaml.
# Any other override (env.complexity=complex, debug=tiny, ...) is passed to every cell.
defaults:
  - _self_
  - hydra: default
  - paths: default
  - ablation: seed000
  - debug: null
  - optional local: default

task_name: ablate
name: ${ablation.name}
seed: 0
# Overrides applied to every cell (the CLI puts unknown overrides here).
overrides: []
