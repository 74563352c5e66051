# @package _global_
# gazebench data atari-head-synth game=Breakout trials=3 frames=300 out=data/atari_head:
# scripted demonstrations in the Atari-HEAD format (see conf/atari_synth/default.yaml).
defaults:
  - /atari_synth@_here_: default
  - _self_
action: atari-head-synth
