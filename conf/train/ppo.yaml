# train-ppo's (and bench's) train block: the shared one (default.yaml) plus the run's length,
# precision and checkpoint cadence.
defaults:
  - default
  - _self_
total_frames: 100000
# fp32 | bf16 (autocast; slower than fp32 in the PPO loop on the 2-core CPU, see models/policy.py)
precision: fp32
channels_last: true
checkpoint_every_updates: 10
progress: true
