# ablation=fusion_complexity: the contrast the gaze-search paper's claims need, at the seed's
# budget (the train-ppo defaults: 100k frames, 84 px). No gaze vs weighted fusion of the learned
# gaze heatmap, each with and without the gaze reward, in simple and complex kitchens.
# Needs a train-gaze run at env.resolution (gaze=learned, auto).
#
# The gaze reward's "on" value, 0.05, is the fusion preset's 0.5 carried to this reward's
# scale: reward.scale=0.1 multiplies the task terms (success bonus 10 -> 1) but not the gaze
# reward, so 0.05 keeps the gaze reward's ratio to the task reward that 0.5 has at scale 1.
name: fusion_complexity
command: train-ppo
kind: grid
base:
  - gaze=learned
grid:
  env.complexity: [simple, complex]
  fusion: [none, weighted]
  reward.gaze_scale: [0.0, 0.05]
seeds: 3
eval_episodes: 50
metrics:
  success_rate: eval/success_rate
  spl: eval/spl
  episode_length: eval/episode_length
  gaze_iou: eval/gaze_iou   # gaze-object alignment of the policy's views (every cell has the gaze model)
compare:                  # within each complexity: Welch t-test + CI of the difference, Holm-corrected
  - {factor: fusion, a: weighted, b: none}
  - {factor: reward.gaze_scale, a: 0.05, b: 0.0}
  # "the advantage grows with complexity": (weighted - none in complex) - (the same in simple),
  # per gaze reward setting (a Welch-Satterthwaite contrast of four groups of seeds)
  - {factor: fusion, a: weighted, b: none, by: env.complexity, by_a: complex, by_b: simple}
