# Peek-a-bot's Table 3 on KitchenSearch: one factor at a time around its bold baseline (the
# first value of each factor: memory on, ReLU, one hidden layer, the critic as the policy,
# epsilon-clip 0.2, FOV 30). The metric is the average episode length (lower is better), with
# success beside it. `paper` is the published figure of each cell (UE5, 1500 steps, on an RTX
# 4090), shown in its own column so that nobody takes it for ours.
#   gazebench ablate ablation=peekabot_rl                                         # the paper's profile (GPU)
#   gazebench ablate ablation=peekabot_rl "ablation.base=['experiment=peekabot_short']"   # 2 CPU cores
name: peekabot_rl
command: train-ppo
kind: ofat
base: [experiment=peekabot]
grid:
  policy.memory: [lstm, none]
  policy.activation: [relu, elu, tanh]
  policy.hidden_sizes: ["[128]", "[128,128]", "[128,128,128,128]"]
  policy.critic_hidden_sizes: [null, "[64]", "[256]"]
  algo.clip_epsilon: [0.2, 0.1, 0.3]
  env.fov_deg: [30, 60, 90]
seeds: 3
eval_episodes: 20
metrics:
  episode_length: eval/episode_length
  success_rate: eval/success_rate
  steps_to_success: eval/mean_steps_success
compare:
  - {factor: policy.memory, a: none, b: lstm, metric: episode_length}
paper:
  label: "(paper: UE5, 1500 steps, RTX 4090)"
  metric: episode_length
  values:                 # Table 3 of Peek-a-bot: average episode length
    baseline: 23.0
    policy.memory=none: 37.9
    policy.activation=elu: 29.7
    policy.activation=tanh: 23.8
    policy.hidden_sizes=[128,128]: 56.9
    policy.hidden_sizes=[128,128,128,128]: 157.5
    env.fov_deg=60: 50.0
    env.fov_deg=90: 25.9
