# The synthetic observer on the env's privileged segmentation: an upper bound, not a model.
source: observer
