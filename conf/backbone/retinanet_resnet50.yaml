# torchvision's RetinaNet with a ResNet50 FPN, frozen: its top_k boxes as the observation
# (x, y, w, h, score, COCO class one-hot; zeros where nothing is detected). weights: null |
# COCO_V1 | a local state-dict file. See fasterrcnn_mobilenet_v3.yaml.
_target_: gazebench.models.backbones.DetectorBackbone
_partial_: true
arch: retinanet_resnet50_fpn
weights: null
frozen: true
top_k: 10
score_threshold: 0.3
nms_iou: 0.5
