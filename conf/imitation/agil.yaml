# train-tagil: AGIL (Zhang et al. 2018). A second conv tower reads the frames times the
# predicted gaze map of a frozen gaze net (gaze.checkpoint); the towers' outputs are averaged
# before FC 512. Plain cross-entropy.
name: agil
net:
  _target_: gazebench.models.bc_policy.ImitationPolicy
  _partial_: true           # in_frames, resolution and n_actions come from the demonstrations
  gaze_stream: true
  difficulty_input: false
  hidden_dim: 512
  dropout: 0.0
# Weight of the states the T-Gaze difficulty head predicts hard (TAGIL's alpha); 1 = plain CE.
hard_weight: 1.0
