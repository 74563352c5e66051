# FastHeatmap (gazebench/gaze/models.py): a small encoder-decoder, the CPU default, fast
# enough for the PPO loop. Image in, sigmoid heatmap out, both dataset.resolution.
_target_: gazebench.gaze.models.FastHeatmap
resolution: ${dataset.resolution}
width: 16
decoder_stride: 4         # 4 | 2: the output map's stride (2: one more U-Net step, sharper maps)
name: fast_heatmap        # not a constructor argument: the model's name in runs and summaries
# What `loss` and `gaze_train.epochs` default to for this model. kl with 60 epochs on 1000
# generated images of 100 kitchens (conf/dataset/salicon.yaml): AUC-Judd 0.815, CC 0.593 on the
# held-out kitchens (mean of seeds 0-2; 20 epochs: 0.807 / 0.559; 20 epochs on 8 kitchens, the
# previous default: 0.803 / 0.505); the seed's mse with 10 epochs on 200: 0.748 / 0.293
# (docs/results/gaze).
default_loss: kl
default_epochs: 60
