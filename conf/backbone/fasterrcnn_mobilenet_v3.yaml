# torchvision's Faster R-CNN with a MobileNetV3-Large FPN, frozen: its top_k boxes as the
# observation (x, y, w, h, score, COCO class one-hot; zeros where nothing is detected), run at
# the frame's own size. Peek-a-bot gives detectors wide frames: env.width=1024 env.height=128
# env.fov_deg=90. weights: null (random init), COCO_V1 (torchvision's, from torch's hub cache
# or a download) or a local state-dict file. arch fasterrcnn_mobilenet_v3_large_320_fpn is the
# faster low-resolution variant. models/backbones/detectors.py.
_target_: gazebench.models.backbones.DetectorBackbone
_partial_: true
arch: fasterrcnn_mobilenet_v3_large_fpn
weights: null
frozen: true              # boxes carry no gradient: a detector is always frozen
top_k: 10
score_threshold: 0.3      # boxes scored below this are dropped
nms_iou: 0.5              # class-wise NMS (torchvision's batched_nms) before the top-K
