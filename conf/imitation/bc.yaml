# train-tagil: behavioural cloning, the Nature-DQN conv tower on the 4-frame stack, FC 512,
# action logits, plain cross-entropy. No gaze net.
name: bc
net:
  _target_: gazebench.models.bc_policy.ImitationPolicy
  _partial_: true           # in_frames, resolution and n_actions come from the demonstrations
  gaze_stream: false
  difficulty_input: false
  hidden_dim: 512
  dropout: 0.0
# Weight of the states the T-Gaze difficulty head predicts hard (TAGIL's alpha); 1 = plain CE.
hard_weight: 1.0
