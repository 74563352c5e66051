# ablation=fusion_complexity_conv: the seed-000 grid's other two fusions, in complex kitchens,
# at the seed's budget: channel and bottleneck fusion of the learned gaze heatmap, each with and
# without the gaze reward. Together with ablation=fusion_complexity (fusion none and weighted,
# same seeds, same budget, same gaze model) it gives the four fusions that the claim "weighted
# fusion is best in complex kitchens" compares. Needs a train-gaze run at env.resolution.
# The gaze reward's "on" value, 0.05: see fusion_complexity.yaml.
name: fusion_complexity_conv
command: train-ppo
kind: grid
base:
  - gaze=learned
  - env.complexity=complex
grid:
  fusion: [channel, bottleneck]
  reward.gaze_scale: [0.0, 0.05]
seeds: 3
eval_episodes: 50
metrics:
  success_rate: eval/success_rate
  spl: eval/spl
  episode_length: eval/episode_length
  gaze_iou: eval/gaze_iou
compare:                  # Welch t-test + CI of the difference, Holm-corrected
  - {factor: fusion, a: channel, b: bottleneck}
  - {factor: reward.gaze_scale, a: 0.05, b: 0.0}
