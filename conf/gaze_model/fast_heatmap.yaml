# FastHeatmap (gazebench/gaze/models.py): a small encoder-decoder, the CPU default, fast
# enough for the PPO loop. Image in, sigmoid heatmap out, both dataset.resolution.
_target_: gazebench.gaze.models.FastHeatmap
resolution: ${dataset.resolution}
width: 24                 # 16 before the seventeenth session (2.25x fewer conv multiply-adds)
decoder_stride: 2         # 4 | 2: the output map's stride (2: one more U-Net step, sharper maps; 4: before the seventeenth session)
prior: learned            # none | learned | gated: mix in a learned image-independent map (a centre bias); gated: its weight per image
name: fast_heatmap        # not a constructor argument: the model's name in runs and summaries
# What `loss`, `gaze_train.epochs` and `gaze_train.lr_schedule` default to for this model:
# the fixation NLL (DeepGaze's objective) for 20 epochs with a cosine lr on 64,000 generated
# views of 6,400 kitchens (conf/dataset/salicon.yaml), with this file's width 24, stride-2 decoder
# and learned prior: AUC-Judd 0.8542, CC 0.671 on the held-out kitchens, mean of seeds 0-2 (observer
# ceiling 0.864); width 16: 0.8505 / 0.664; at stride 4 without the prior 0.845 / 0.677; with kl,
# 60 epochs and 1,000 views of 100, the previous default: 0.815 / 0.593 (seeds 0-2); the seed's
# mse with 10 epochs on 200: 0.748 / 0.293 (docs/results/gaze).
default_loss: nll
default_epochs: 20
default_lr_schedule: cosine
