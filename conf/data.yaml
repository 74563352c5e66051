# gazebench data <action>: write synthetic datasets and look at environments.
#   gazebench data preview-env env.layout_seed=3
#   gazebench data kitchen-gaze n=200 out=data/kitchen_gaze
#   gazebench data atari-head-synth game=Breakout trials=3 frames=300 out=data/atari_head
# Each action's keys are in conf/action/<action>.yaml.
defaults:
  - _self_
  - hydra: default
  - paths: default
  - env: kitchen
  - action: ???           # preview-env | kitchen-gaze | atari-head-synth
  - debug: none            # none | tiny
  - optional debug/data@_global_: ${debug}   # conf/debug/data/<debug>.yaml
  - optional local: default

task_name: data
name: ${action}
seed: 0
out: null                 # preview-env: the PNG (default <run_dir>/preview.png); datasets: a folder (default the run dir)
