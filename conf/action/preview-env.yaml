# @package _global_
# gazebench data preview-env: egocentric frames drawn beside the top-down map.
action: preview-env
frames: 4
