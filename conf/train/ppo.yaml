# train-ppo's (and bench's) train block: the shared one (default.yaml) plus the run's length,
# precision and checkpoint cadence.
defaults:
  - default
  - _self_
total_frames: 100000
# fp32 | bf16 (autocast; slower than fp32 in the PPO loop on the 2-core CPU, see models/policy.py)
precision: fp32
channels_last: true
# true: each minibatch's loss (encoder, heads, clipped loss) through torch.compile, forward and
# backward: about 11% faster train steps on 2 CPU cores (13% with weighted fusion), after a
# compile of seconds at the first update; needs a C++ compiler and a feed-forward policy.
compile: false
checkpoint_every_updates: 10
progress: true
