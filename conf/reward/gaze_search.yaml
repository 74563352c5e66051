# reward=gaze_search (was reward=seed000): the gaze-guided search paper's shaping. Step and
# collision penalties, paid-once visibility progress, success bonus.
_target_: gazebench.envs.kitchen.rewards.GazeSearchReward
step_penalty: -0.01
collision_penalty: -0.05
repeat_collision_penalty: -0.1
visibility_scale: 1.0
success_bonus: 10.0
# Multiplies the terms above (not the gaze reward). The seed's magnitudes are scale=1.0; 0.1
# keeps value targets near 1, so the value loss does not crowd the policy's share of the
# clipped gradient (docs/results/learning).
scale: 0.1
# Potential-based shaping on the geodesic distance to the goal (Ng et al. 1999): privileged
# (reads the map), so 0 here. shaping_gamma 1 is Habitat's plain difference: with gamma < 1
# and a negative potential, standing still far away would pay (1 - gamma) * distance a step.
geodesic_shaping: 0.0
shaping_gamma: 1.0
# Gaze reward, applied in the main process: + gaze_scale * IoU(gaze >= gaze_threshold, target
# mask) on every non-success step. 0 turns it off. gaze_shaping: dense (that, the seed's) |
# potential (+ shaping_gamma * Φ(s') - Φ(s), Φ = that term and 0 at success: Ng et al. 1999;
# dense can be farmed by keeping the target in view, docs/results/fusion_complexity).
gaze_scale: 0.0
gaze_threshold: 0.3
gaze_shaping: dense
