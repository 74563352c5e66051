# No gaze heatmap.
source: none
