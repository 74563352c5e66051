# Bottom-up Itti-Koch saliency computed from the frame.
source: saliency
