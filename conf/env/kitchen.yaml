# KitchenSearch: find a target object in procedural MuJoCo kitchens (gazebench/KitchenSearch-v0).
# envs per update, and the processes that step them (1 = all in this process; main_envs below).
# 16 (the seed used 4): more layouts per update; docs/results/learning.
num_envs: 16
workers: 1
# true: each worker's envs are two halves; the workers render one while this process runs the
# policy on the other (envs/subproc.py, algos/pipeline.py). With workers: 1 that is one worker
# process. Needs an even number of envs a worker and a policy without memory (else lock-step).
# Off by default: on 2 cores it speeds env stepping (bench env) but not PPO (docs/results/bench).
double_buffer: false
# envs this (the main) process steps itself with workers >= 2. auto: an equal share in
# lock-step, beside workers - 1 worker processes (one pipe round trip a step, and no core left
# waiting: docs/results/bench), none when double-buffered (it runs the policy meanwhile);
# 0: every env in `workers` worker processes; k: k here, the rest in workers - 1 processes.
main_envs: auto
resolution: 84            # square frames; env.width/env.height override it for wide ones
width: null               # null = resolution; e.g. 1024 x 128 for detectors (Peek-a-bot)
height: null
fov_deg: 90               # horizontal field of view (the vertical one follows the aspect ratio)
complexity: simple        # simple | cluttered | complex
target: microwave         # microwave | fridge | toaster | kettle
obstacles: false
background: plain         # plain | textured
actions: full             # full | seed7
stop_action: false        # ObjectNav protocol: success needs STOP
grid_m: 0.25
max_steps: 200
done_on_success: true
split: train              # train | test: disjoint layout-seed ranges
layout_seed: null         # null = a new layout every episode
success_distance_m: 1.5
success_visible_fraction: 0.05
start_max_geodesic_m: null  # start within this geodesic distance of a success cell (easy tasks)
# Start-distance curriculum (training only; eval always turns it off): starts lie within a
# geodesic radius of the goal that grows linearly from curriculum_start_m to the whole layout
# over the first curriculum_frames frames of the run. null = off.
# On by default (docs/results/learning: held-out success at 100k frames 0.72 and 0.52 on seeds
# 0 and 1, against 0.00 and 0.36 without); the seed had none: env.curriculum_start_m=null.
curriculum_start_m: 1.0
curriculum_frames: 80000
