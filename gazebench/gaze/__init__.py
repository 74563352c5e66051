"""Gaze: datasets, heatmaps and the image features of the temporal gaze network.

- `gazebench.gaze.heatmap`: fixation points -> blurred, normalised gaze maps (the one place)
- `gazebench.gaze.flow`: Farnebäck optical flow between consecutive frames
- `gazebench.gaze.saliency`: Itti-Koch bottom-up saliency
- `gazebench.gaze.data`: Atari-HEAD loader, synthetic Atari-HEAD writer, preprocessing cache
"""
