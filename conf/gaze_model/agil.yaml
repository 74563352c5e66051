# AGIL's gaze network, as the TAGIL reference code's gaze baseline builds it: frame, Farnebäck
# flow and Itti-Koch saliency branches, each AGIL's encoder (32@8/4, 64@4/2, 64@3/1) and its
# mirrored deconvolutions; the three maps are averaged, then a spatial log-softmax over pixels,
# trained with KL only (eps 1e-10) against the Atari-HEAD gaze map. T-Gaze's baseline in Table 1.
_target_: gazebench.gaze.models.AGILGazeNet
in_frames: 4
flow_channels: 2          # 2 for dataset.flow_mode=dxdy, 1 for magnitude; 0 drops the branch
saliency_channels: 1      # 0 drops the branch (both 0: AGIL's frames-only net, Zhang et al. 2018)
dropout: 0.0
name: agil
default_loss: kl
default_smote: none       # no difficulty head to oversample for
