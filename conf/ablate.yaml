# gazebench ablate ablation=<preset>: a grid (or one-factor-at-a-time) of train runs around a
# base config, with seeds, then tables (mean ± std, bootstrap CIs, IQM, comparisons) and plots.
# Presets: conf/ablation/*.yaml. Any other override (env.complexity=complex, debug=tiny, ...)
# is passed to every cell.
defaults:
  - _self_
  - hydra: default
  - paths: default
  - ablation: fusion
  - debug: none            # none | tiny
  - optional local: default

task_name: ablate
name: ${ablation.name}
seed: 0
# Overrides applied to every cell (the CLI puts unknown overrides here).
overrides: []
# An ablate run dir to finish: its finished runs are kept, the others run (again) there.
# `gazebench ablate resume=<dir>` brings back that run's overrides.
resume: null
ablate:
  # runs at a time, each in its own process with cores // jobs threads. 2 x 1 thread beat
  # 1 x 2 threads on 2 cores (python -m gazebench.bench.ablate_jobs measures it; re-measure yours)
  jobs: 2
  # the order runs start in, within a study: cells (every seed of a cell, then the next cell) |
  # seeds (every cell of seed 0, then of seed 1, ...: an ablation stopped part-way holds whole
  # seeds of every cell). The runs' numbers do not change, so a resumption may change it.
  order: cells
  # the studies to run: null = all of the preset's (its `studies:`, then the main grid, `main`),
  # or a list of their names, e.g. ablate.studies=[gaze] runs TAGIL's Table 1 alone. A study
  # that reads another's checkpoints (checkpoint_from) needs that one listed too (its finished
  # runs are not rerun). The runs keep their numbers: `resume=<dir> ablate.studies=null` adds the rest.
  studies: null
  # torch threads of each run (every command's own threads key); null = cores // jobs. Set it to
  # leave cores free on a shared machine: ablate.jobs=1 ablate.threads=1 uses one core.
  threads: null
  # where the runs execute: local (spawned processes here) | slurm (one Slurm job per run,
  # through submitit: needs `pip install 'gazebench[slurm]'` and sbatch) | submitit_local
  # (submitit's local executor). `gazebench ablate ... launcher=slurm` is the short form.
  launcher: local
  slurm:                  # ablate.launcher=slurm|submitit_local: each run's job
    partition: null       # null: the cluster's default partition
    timeout_min: 720
    cpus_per_task: 2      # the run's torch threads too (unless ablate.threads is set)
    mem_gb: null
    additional: {}        # any other sbatch option, e.g. {account: myproj, qos: short}
  estimate: true          # time a short warm-up of the first train-ppo run (other commands: from finished runs); print the estimate (launcher=local)
  ci: 0.95                # bootstrap confidence level of every CI in the tables and curves
  bootstrap_reps: 2000
  curves: null            # metrics.jsonl keys to plot; null = the preset's metrics (train/ and eval/)
