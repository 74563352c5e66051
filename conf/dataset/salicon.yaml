# Fixation data in the SALICON layout (gazebench/gaze/data/salicon.py): images/{train,val},
# fixations/{train,val}/*.mat (a `gaze` entry per observer), optional maps/{train,val}. The
# real SALICON release and a kitchen-gaze set (`gazebench data kitchen-gaze`) read the same.
defaults:
  - /kitchen_gaze@generate: default
  - _self_

name: salicon
root: null                # null: write a kitchen-gaze set (see `generate`) into <run_dir>/kitchen_gaze first
resolution: ${env.resolution}  # model input and heatmap size; a PPO env using the model must match
sigma_px: 19.0            # fixation blur in pixels of the original image, where maps/ has no map
use_maps: true            # prefer maps/ where present
# generate: the kitchen-gaze keys (conf/kitchen_gaze/default.yaml), used when root is null
generate:
  # 64,000 images of 6,400 kitchens (51,200 training views of 5,120, the rest held out). The
  # fixation NLL gains with the data: 0.822, 0.843, 0.846 AUC-Judd at 1,000 / 16,000 / 64,000
  # views (seed 0; docs/results/gaze). About 5 min to write and 1.5 GB on disk (observer maps
  # of val only); the `data kitchen-gaze` default is 200 images of 8 kitchens.
  n: 64000
  layouts: 6400
