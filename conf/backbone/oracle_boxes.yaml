# The upper bound for box observations: the boxes of the objects visible in the frame, from the
# env's part-kind segmentation (privileged), in the detectors' format (x, y, w, h, score 1,
# part-kind one-hot), largest first. It tells "the detector failed" from "the policy failed".
_target_: gazebench.models.backbones.OracleBoxes
_partial_: true
frozen: true
top_k: 10
min_pixels: 4             # smaller regions are not boxed
