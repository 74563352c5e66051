"""Image backbones, gaze-fusion modules and actor-critic heads, shared by PPO and BC."""
