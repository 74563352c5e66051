# How a training run executes: length, precision, threads, checkpoints, logging.
total_frames: 100000
# fp32 | bf16 (autocast; slower than fp32 in the PPO loop on the 2-core CPU, see models/policy.py)
precision: fp32
channels_last: true
# where the networks run: cpu | cuda | cuda:<index> | auto (CUDA if there is one); envs render on CPU
device: cpu
# torch intra-op threads; null = all cores
threads: null
checkpoint_every_updates: 10
keep_checkpoints: 3
progress: true
tensorboard: true
