# gazebench export onnx checkpoint=<run dir>: a train-ppo policy as policy.onnx, or a train-gaze
# image model as gaze.onnx, in this command's run dir. `gazebench eval checkpoint=<policy.onnx>`
# evaluates an exported policy.
defaults:
  - _self_
  - hydra: default
  - paths: default
  - debug: none            # none | tiny
  - optional local: default

task_name: export
name: ${format}
seed: 0
format: onnx
checkpoint: null
tolerance: 1.0e-4         # largest |onnxruntime - PyTorch| on random inputs for the file to be kept
