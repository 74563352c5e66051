# @package _global_
# gazebench data kitchen-gaze n=200 out=data/kitchen_gaze: a SALICON-layout fixation dataset
# of KitchenSearch views with synthetic observers (see conf/kitchen_gaze/default.yaml).
defaults:
  - /kitchen_gaze@_here_: default
  - _self_
action: kitchen-gaze
