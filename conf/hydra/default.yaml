# Hydra's output dir is the run dir (DESIGN). chdir stays false: code writes only under it.
run:
  dir: ${gb_unique_dir:${paths.runs_dir}/${task_name}/${now:%Y-%m-%d}_${now:%H-%M-%S}_${gb_sanitize:${name}}}
sweep:
  dir: ${gb_unique_dir:${paths.runs_dir}/${task_name}/multirun/${now:%Y-%m-%d}_${now:%H-%M-%S}_${gb_sanitize:${name}}}
  subdir: ${hydra.job.num}
job:
  name: ${task_name}
  chdir: false
job_logging:
  formatters:
    simple:
      format: "[%(asctime)s][%(levelname)s] %(message)s"
      datefmt: "%H:%M:%S"
  root:
    level: INFO
