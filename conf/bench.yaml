# gazebench bench env|ppo|gaze|frozen|data|all: throughput as ratios against references measured in the same run.
defaults:
  - _self_
  - hydra: default
  - paths: default
  - env: kitchen
  - reward: gaze_search
  - backbone: nature_cnn
  - fusion: none
  - gaze: none
  - policy: actor_critic
  - algo: ppo
  - train: ppo
  - debug: none            # none | tiny
  - optional debug/bench@_global_: ${debug}   # conf/debug/bench/<debug>.yaml
  - optional local: default

task_name: bench
name: ${suite}
seed: 0
suite: all                # env | ppo | gaze | frozen | data | all
bench:
  seconds: 3.0            # per timed block
  repeats: 3              # env: interleaved raw/env blocks, median taken
  frames: 2048            # ppo: frames per contender, after one warm-up update each
  train_frames: 4096      # ppo: a real train-ppo run of the same config, for train_vs_bench
  workers: 2              # env: the "all workers" figure
  sb3_vec_env: dummy      # dummy (SB3's default) | subproc
  gaze_checkpoint: auto   # gaze: the learned model to time (auto = newest train-gaze run)
  data:                   # data: Atari-HEAD preprocessing and train-tagil speed
    frames: 600
    game: Breakout
    threads: 2
    tagil_policies: [bc, tagil]
    tagil: {batch_size: 64, resolution: 84, frames: 256, threads: 2, seed: 0}
