# A kitchen-gaze dataset: KitchenSearch views of training layouts with synthetic observers'
# fixations, written in the SALICON layout (gazebench/gaze/data/kitchen_gaze.py). The views
# use the `env:` config (resolution, fov_deg, target, complexity...).
defaults:
  - /observer@observer: kitchen
  - _self_

n: 200                    # images, train + val
val_fraction: 0.2
layouts: 8                # distinct training layouts; val images use their own ones
near_target_fraction: 0.5 # views from a success cell facing the target
observers: 3              # simulated observers per image, each with its own rng stream
pitches_deg: [-30, 0]     # pitches of the random views
observer_maps: val        # val | all: the splits whose observer density maps are kept (the ceiling reads val's)
