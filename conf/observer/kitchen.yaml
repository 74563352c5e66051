# The synthetic KitchenSearch observer (gazebench/gaze/data/observer.py): a seeded mixture of
# target, task context, salient objects and centre bias. It stands in for eye-tracking data;
# no person's gaze was recorded in these kitchens.
_target_: gazebench.gaze.data.observer.KitchenObserver
_convert_: all
weights:                  # mixture weights; a component with no support in a frame drops out
  target: 0.6             # once in view, searchers fixate the target
  context: 0.2            # where such targets usually are: countertops, not floors
  salient: 0.1            # Itti-Koch saliency on object pixels
  centre: 0.1             # central fixation bias (Tatler 2007)
n_fixations: 10           # per observer and frame
blur_sigma_px: 3.0        # heatmap blur, in pixels of the frame
context_kinds:            # part kind -> weight of its pixels in the context component
  counter: 1.0
  island: 1.0
  cabinet: 0.5
  stove: 0.5
  sink: 0.5
  appliance: 0.5
  fridge: 0.25
  table: 0.25
salient_kinds: [target, distractor, appliance, sink, stove, obstacle, chair]
centre_sigma: 0.25        # fraction of the frame side
min_target_pixels: 1      # the target counts as visible from this many mask pixels
seed: ${seed}
