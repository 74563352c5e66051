# The seed's simple-vs-complex contrast: does weighted fusion of the learned gaze heatmap help
# more in complex kitchens (L-shaped or two-room, more distractors) than in simple ones?
# Needs a train-gaze run at env.resolution (gaze=learned, auto).
name: complexity
command: train-ppo
kind: grid
base:
  - gaze=learned
  - experiment=ablation_short
grid:
  env.complexity: [simple, complex]
  fusion: [none, weighted]
seeds: 3
eval_episodes: 20
metrics:
  success_rate: eval/success_rate
  spl: eval/spl
  episode_length: eval/episode_length
compare:                  # per complexity: Welch t-test + CI of the difference, Holm-corrected
  - {factor: fusion, a: weighted, b: none}
