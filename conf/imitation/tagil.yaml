# train-tagil: TAGIL. AGIL's two towers plus T-Gaze's predicted P(hard) concatenated to the
# flattened features before FC 512, and a weighted cross-entropy. Needs a T-Gaze
# gaze.checkpoint (it has the difficulty head).
name: tagil
net:
  _target_: gazebench.models.bc_policy.ImitationPolicy
  _partial_: true           # in_frames, resolution and n_actions come from the demonstrations
  gaze_stream: true
  difficulty_input: true
  hidden_dim: 512
  dropout: 0.0
# w = alpha for states T-Gaze predicts hard, 1 otherwise; alpha = 2 in the TAGIL paper.
hard_weight: 2.0
