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
  n: 1000                 # images, train + val (the `data kitchen-gaze` default is 200): 5x the
                          # data lifts CC 0.46 -> 0.53 with kl (docs/results/gaze)
  layouts: 100            # 80 train and 20 val kitchens (the `data kitchen-gaze` default: 8);
                          # against 6 and 2, CC +0.05 on held-out kitchens, seeds 0-2 (docs/results/gaze)
