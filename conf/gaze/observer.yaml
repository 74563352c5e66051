# The synthetic observer on the env's privileged segmentation: an upper bound, not a model.
# Its weights are conf/observer/kitchen.yaml (override e.g. gaze.observer.weights.target=0.8).
defaults:
  - /observer@observer: kitchen
  - _self_
_target_: gazebench.gaze.provider.ObserverGaze   # its class: GazeSource.from_config builds it
source: observer
