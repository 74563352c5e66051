# How a training run executes: length, precision, threads, checkpoints, logging.
total_frames: 100000
# fp32 | bf16 (autocast) | auto (bf16 where the CPU has native bf16)
precision: auto
channels_last: true
# torch intra-op threads; null = all cores
threads: null
checkpoint_every_updates: 10
keep_checkpoints: 3
progress: true
tensorboard: true
