# Deprecated: the old name of ablation=fusion, kept so that old commands and configs run
# (the CLI rewrites `ablation=seed000` and says so).
defaults:
  - fusion
  - _self_
