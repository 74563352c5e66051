# ablation=fusion (was ablation=seed000): the gaze-search paper's comparison. No gaze vs
# channel, bottleneck and weighted fusion of the learned gaze heatmap, each with and without
# the gaze reward. Needs a train-gaze run (gaze=learned, auto).
name: fusion
command: train-ppo
kind: grid                # grid | ofat (one factor at a time around the first values)
base:
  - gaze=learned
  - experiment=ablation_short
grid:
  fusion: [none, channel, bottleneck, weighted]
  reward.gaze_scale: [0.0, 0.5]
seeds: 3
eval_episodes: 20         # 0 = report the final train metrics instead of a held-out eval
metrics:
  success_rate: eval/success_rate
  spl: eval/spl
  episode_length: eval/episode_length
compare:                  # Welch t-test + bootstrap CI of the difference, Holm-corrected
  - {factor: fusion, a: channel, b: none}
  - {factor: fusion, a: bottleneck, b: none}
  - {factor: fusion, a: weighted, b: none}
