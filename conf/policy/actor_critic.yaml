# Actor and critic heads on the shared encoder. hidden_sizes: MLP layers before the policy head;
# critic_hidden_sizes: before the value head (null = the same as hidden_sizes). Peek-a-bot's
# baseline: one layer of 128 each (Table 3 varies them separately).
hidden_sizes: []
critic_hidden_sizes: null
activation: relu          # relu | tanh | elu | gelu
# memory: none | lstm | gru, a recurrent layer of memory_size between the encoder and both
# heads (TorchRL's LSTMModule/GRUModule; Peek-a-bot: lstm, 128). PPO then trains on whole
# rollout segments: algo.minibatch_size must be a multiple of algo.rollout_steps.
memory: none
memory_size: 128
