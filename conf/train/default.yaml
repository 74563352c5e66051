# How a training run executes, the same for every trainer (train-ppo, train-gaze, train-tagil):
# where the networks run, torch threads, checkpoints kept, logging. Each trainer's own knobs are
# under its algorithm group: algo (PPO), gaze_train (gaze models), bc (cloning). train-ppo's run
# length and precision: train=ppo (conf/train/ppo.yaml).
# where the networks run: cpu | cuda | cuda:<index> | auto (CUDA if there is one); envs render on CPU
device: cpu
# torch intra-op threads; null = all cores
threads: null
keep_checkpoints: 3       # checkpoints kept under checkpoints/ (the newest)
tensorboard: true
