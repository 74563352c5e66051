# Any ONNX feature extractor, run by onnxruntime (Peek-a-bot runs its encoders in-engine through
# NNE). Input: one float (B, 3, H, W) image in [0, 1]; output (B, D) or a map (mean-pooled). D
# is read from the model. Frozen only: `gazebench train ppo backbone=onnx backbone.path=enc.onnx`.
_target_: gazebench.models.backbones.onnx.OnnxBackbone
_partial_: true
path: null
mean: null                # e.g. [0.485, 0.456, 0.406] with std, if the model does not normalise
std: null
frozen: true
