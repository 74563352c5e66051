# @package _global_
# The short budget of the ablation presets (debug=tiny, later in the defaults, still shrinks it).
train:
  total_frames: 30000
env:
  curriculum_frames: 24000  # the defaults' 80k-frame curriculum, scaled to this budget
