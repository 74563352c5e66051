# PPO defaults, as in the seed (and CleanRL/SB3 Atari PPO).
lr:
  # constant | linear (anneals from start to end over train.total_frames, as PPO's Atari
  # setting, Schulman et al. 2017). The seed and SB3 use constant; linear scored 0.69 against
  # 0.42 held-out success at 100k frames over 5 seeds (docs/results/learning/lr_schedule).
  kind: linear
  start: 3.0e-4
  end: 0.0
rollout_steps: 32         # per env (the seed: 128 with 4 envs; the same 512 frames per update)
minibatch_size: 64
epochs: 4
gamma: 0.99
gae_lambda: 0.95
clip_epsilon: 0.2
entropy_coef: 0.01
value_coef: 0.5
max_grad_norm: 0.5
advantage_norm: minibatch # minibatch: (A-mean)/(std+1e-8) per minibatch, as SB3 | batch: once per rollout | none
value_loss: l2            # l2: value_coef * MSE, as SB3 (no 0.5) | l1 | smooth_l1
adam_eps: 1.0e-5
