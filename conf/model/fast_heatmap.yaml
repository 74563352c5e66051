# FastHeatmap (gazebench/gaze/models.py): a small encoder-decoder, the CPU default, fast
# enough for the PPO loop. Image in, sigmoid heatmap out, both dataset.resolution.
_target_: gazebench.gaze.models.FastHeatmap
resolution: ${dataset.resolution}
width: 16
name: fast_heatmap        # not a constructor argument: the model's name in runs and summaries
default_loss: mse         # what `loss` defaults to for this model
