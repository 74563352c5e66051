# T-Gaze (TAGIL): frames, Farnebäck flow and Itti-Koch saliency branches, a gaze head (KL) and
# a difficulty head (focal loss). Its training settings are under `difficulty:` in
# conf/train_gaze.yaml, its class-imbalance handling under `smote`.
_target_: gazebench.gaze.models.TGaze
in_frames: 4
flow_channels: 2          # 2 for dataset.flow_mode=dxdy, 1 for magnitude, 0 drops the branch
saliency_channels: 1      # 0 drops the branch
# The difficulty head reads the combined 7 x 7 feature map pooled to grid x grid and flattened
# (0: a global mean, which loses where the objects are and collapses to "easy").
difficulty_grid: 7
difficulty_hidden: [128, 64]
dropout: 0.3              # in the difficulty head
encoder_dropout: 0.0
name: tgaze
default_loss: kl
default_smote: temporal   # the TAGIL code's SMOTE: interpolated hard states (gaze/train.py)
