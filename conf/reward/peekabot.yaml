# Peek-a-bot: r = λg·goal + λc·collision + λh·haste + λp·proximity.
_target_: gazebench.envs.kitchen.rewards.PeekabotReward
goal: 1.0
collision: 0.1
haste: 0.001
proximity: 0.001
# Gaze reward (see gaze_search.yaml); 0 turns it off.
gaze_scale: 0.0
gaze_threshold: 0.3
gaze_shaping: dense        # dense | potential (shaping_gamma 1), see gaze_search.yaml
