# The IMPALA ResNet (Espeholt et al. 2018): 3 stacks of conv, max-pool and 2 residual blocks.
_target_: gazebench.models.backbones.ImpalaCNN
_partial_: true
channels: [16, 32, 32]
out_dim: 256
frozen: false
