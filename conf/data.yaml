# gazebench data <action>: write synthetic datasets and look at environments.
#   gazebench data preview-env env.layout_seed=3
defaults:
  - _self_
  - hydra: default
  - paths: default
  - env: kitchen
  - debug: null
  - optional local: default

task_name: data
name: ${action}
seed: 0
action: ???               # preview-env
# preview-env: egocentric frames drawn beside the top-down map
frames: 4
out: null                 # output file; default <run_dir>/preview.png
