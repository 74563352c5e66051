# gazebench train-gaze: a gaze model on fixation data. Image heatmap models train on SALICON-
# layout data, the Atari nets (AGIL, T-Gaze) on Atari-HEAD:
#   gazebench train-gaze                                    # fast_heatmap on a generated kitchen-gaze set
#   gazebench train-gaze gaze_model=resnet_heatmap dataset.root=data/salicon loss=kl
#   gazebench train-gaze gaze_model=tgaze dataset=atari_head dataset.root=data/atari_head dataset.game=breakout
defaults:
  - _self_
  - hydra: default
  - paths: default
  - env: kitchen          # views of a generated kitchen-gaze set; the image models' resolution
  - gaze_model: fast_heatmap  # fast_heatmap | resnet_heatmap | agil | tgaze
  - dataset: salicon      # salicon (image models) | atari_head (agil, tgaze)
  - train: default        # device, threads, checkpoints kept, logging (every trainer's)
  - experiment: null
  - debug: none            # none | tiny
  - optional debug/train_gaze@_global_: ${debug}   # conf/debug/train_gaze/<debug>.yaml
  - optional local: default

task_name: train-gaze
name: ${gaze_model.name}
seed: 0
# A previous train-gaze run dir (or one of its checkpoints/epoch_*.pt) to continue, in a new run
# dir; the config must match that run's, except gaze_train.epochs (to extend it), checkpointing,
# logging, threads and the device.
resume: null
loss: ${gaze_model.default_loss}  # image models: mse (the seed's) | kl | nll; agil and tgaze: kl
# tgaze: temporal (its default) | feature | none (see gazebench/gaze/train.py); others: none
smote: ${oc.select:gaze_model.default_smote,none}
gaze_train:
  epochs: ${oc.select:gaze_model.default_epochs,10}  # the model may set its own (fast_heatmap: 20)
  batch_size: 32
  lr: 1.0e-3
  # constant | cosine: decays lr towards 0 over gaze_train.epochs, set once an epoch; the model
  # may set its own
  lr_schedule: ${oc.select:gaze_model.default_lr_schedule,constant}
  weight_decay: 0.0       # L2 on all weights (the difficulty head has its own below)
  hflip: false            # image models: mirror each training image and its map with p = 0.5
  # Atari models (agil, tgaze): translate each training sample (frames, flow, saliency and gaze
  # target together) by up to this many pixels, edges repeated (RAD / DrQ's random shift); 0: off
  shift: 0
  images: 4               # validation examples shown as frame | prediction | target
difficulty:               # tgaze's difficulty head (TAGIL)
  kl_weight: 0.3          # loss = 0.3*KL + 0.7*FL, TAGIL §3
  focal_weight: 0.7
  # Focal loss (Lin et al. 2017), gamma 2. alpha null weights both classes 1, which is what
  # the TAGIL code's keras_cv FocalLoss(alpha=0.25) does on its 2-way softmax: it sums the
  # binary loss over both one-hot columns, alpha on one and 1 - alpha on the other, for every
  # state. A number is Lin et al.'s alpha_t (alpha for hard, 1 - alpha for easy states).
  focal_alpha: null
  focal_gamma: 2.0
  weight_decay: 1.0e-4    # L2 on the difficulty head
  smote_increase: 10      # new hard samples per real one (TAGIL code's minority_increase)
  smote_k_neighbors: 5    # SMOTE's neighbours (smote=feature)
  # A number r: the run fails (exit 2, no gaze.pt) when the head predicts fewer than r times the
  # true share of validation states hard (it has collapsed to "easy"). The tagil ablation: 0.25.
  min_predicted_hard_ratio: null
