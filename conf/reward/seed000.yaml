# Deprecated: the old name of reward=gaze_search, kept so that old commands and configs run
# (the CLI rewrites `reward=seed000` and says so).
defaults:
  - gaze_search
  - _self_
