# Actor and critic heads on the shared encoder. hidden_sizes: MLP layers before each head.
hidden_sizes: []
activation: relu          # relu | tanh | elu | gelu
