# Where run directories go. Set GAZEBENCH_RUNS_DIR to keep them elsewhere.
runs_dir: ${oc.env:GAZEBENCH_RUNS_DIR,runs}
# The run dir is Hydra's output dir; tests point it at a tmp dir.
output_dir: ${hydra:runtime.output_dir}
