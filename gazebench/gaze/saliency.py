"""Itti-Koch bottom-up saliency (the T-Gaze saliency branch).

L. Itti, C. Koch, E. Niebur, "A model of saliency-based visual attention for rapid scene
analysis", IEEE TPAMI 20(11), 1998. Feature channels (intensity, colour opponency RG/BY,
orientation at 0/45/90/135 deg) on dyadic Gaussian pyramids; centre-surround differences
between a centre level c in {2,3,4} and a surround level s = c + {3,4}; the normalisation
operator N(.) promotes maps with few strong peaks; conspicuity maps are summed across
scales and channels into one saliency map.

opencv-python-headless has no cv2.saliency module, so this is written with cv2.pyrDown,
cv2.getGaborKernel and cv2.filter2D. All images of a batch travel together as the channels of
one array (at most 128 per OpenCV call); `gazebench bench gaze` times the sources.
"""

from __future__ import annotations

import cv2
import numpy as np

CENTRE_LEVELS = (2, 3, 4)  # Itti et al. 1998, §2.1
SURROUND_DELTAS = (3, 4)  # s = c + delta, Itti et al. 1998, §2.1
ORIENTATIONS_DEG = (0.0, 45.0, 90.0, 135.0)
# Itti's level 0 is a 640×480 image, so objects span many pixels at the centre levels. Atari
# frames are already small: the input is taken as level 2 (a virtual level 0 would be 4x its
# size), which keeps the paper's ratios of object size to level size and leaves the deepest
# surround (level 8) at 2×2 for an 84×84 input instead of a single pixel.
INPUT_LEVEL = 2
# Feature maps are summed at level 4, the coarsest centre level, as in the paper.
OUTPUT_LEVEL = 4
# A local maximum counts for N(.) only above 1/10 of the map's range, as in the
# SaliencyToolbox's maxNormalizeLocalMax (Walther & Koch 2006); lower ones are noise.
_LOCAL_MAX_THRESHOLD = 0.1
# Hue is undefined for dark pixels: colour is only kept where I > max(I)/10 (Itti 1998, §2.1).
_DARK_FRACTION = 0.1
_BATCH = 32  # images per chunk: 4 orientations x 32 = 128 channels
_DILATE_KERNEL = np.ones((3, 3), np.uint8)
# Feature values are fractions of full intensity; a contrast below 1e-4 (0.03 grey levels of
# 255) is rounding noise.
_MIN_PEAK = 1e-4


def _gabor_kernels() -> list[np.ndarray]:
    # lambda 4 px with sigma 0.56*lambda gives a one-octave bandwidth; gamma 0.5 elongates
    # the envelope along the stripes for orientation selectivity. The DC term is removed so
    # flat regions give no orientation response.
    kernels = []
    for theta in ORIENTATIONS_DEG:
        k = cv2.getGaborKernel((9, 9), 2.25, np.deg2rad(theta), 4.0, 0.5, 0.0, ktype=cv2.CV_32F)
        kernels.append((k - k.mean()).astype(np.float32))
    return kernels


_GABOR = _gabor_kernels()


def _hwk(a: np.ndarray, k: int) -> np.ndarray:
    """OpenCV drops a trailing channel axis of size 1; put it back."""
    return a.reshape(a.shape[0], a.shape[1], k)


def _pyramid(x: np.ndarray) -> dict[int, np.ndarray]:
    """Gaussian pyramid {level: (h, w, K)} from INPUT_LEVEL to the deepest surround level."""
    k = x.shape[2]
    levels = {INPUT_LEVEL: x}
    for level in range(INPUT_LEVEL + 1, max(CENTRE_LEVELS) + max(SURROUND_DELTAS) + 1):
        levels[level] = _hwk(cv2.pyrDown(levels[level - 1]), k)
    return levels


def _resize(x: np.ndarray, shape_hw: tuple[int, int]) -> np.ndarray:
    """Bilinear when enlarging (Itti's interpolation of the surround), area when shrinking."""
    if x.shape[:2] == shape_hw:
        return x
    k = x.shape[2]
    shrink = shape_hw[0] < x.shape[0]
    interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return _hwk(cv2.resize(x, (shape_hw[1], shape_hw[0]), interpolation=interp), k)


def _normalise_n(maps: np.ndarray) -> np.ndarray:
    """Itti's N(.) on (h, w, K) maps: scale each to [0, 1], then multiply by (1 - m)^2 where m
    is the mean of its local maxima other than the global one (Itti et al. 1998, §2.2)."""
    k = maps.shape[2]
    peak = maps.max(axis=(0, 1))
    # A map whose peak is float noise (e.g. B-Y of a red/green image) is empty, not
    # something to stretch to [0, 1].
    inv_peak = np.where(peak > _MIN_PEAK, 1.0 / np.maximum(peak, _MIN_PEAK), 0.0)
    scaled = maps * inv_peak.astype(np.float32)
    # Maxima are found on the map quantised to 1/1000 of its range, so float noise on a flat
    # plateau (1e-7 apart) cannot turn half of it into "maxima" and swing the weight.
    quantised = np.rint(scaled * 1000.0)
    dilated = _hwk(cv2.dilate(quantised, _DILATE_KERNEL), k)
    is_max = (quantised >= dilated) & (quantised > 1000.0 * _LOCAL_MAX_THRESHOLD)
    count = is_max.sum(axis=(0, 1))
    total = (scaled * is_max).sum(axis=(0, 1))
    # Mean of the other maxima: remove the global maximum itself (value 1 after scaling).
    mean_others = np.where(count > 1, (total - 1.0) / np.maximum(count - 1, 1), 0.0)
    return scaled * ((1.0 - mean_others) ** 2).astype(np.float32)


def _centre_surround_sum(levels: dict[int, np.ndarray], out_hw: tuple[int, int]) -> np.ndarray:
    """Sum over (c, s) of N(|X(c) - X(s)|) at the output level (across-scale addition).

    The surround is interpolated to the centre's size and subtracted there, as in the paper;
    each difference map is then brought to the output level before N(.) (the paper applies
    N at level c), which makes N 16 times cheaper for c = 2 and changes little.
    """
    acc = np.zeros((*out_hw, levels[INPUT_LEVEL].shape[2]), dtype=np.float32)
    for c in CENTRE_LEVELS:
        centre = levels[c]
        for delta in SURROUND_DELTAS:
            surround = _resize(levels[c + delta], centre.shape[:2])
            diff = _hwk(cv2.absdiff(centre, surround), centre.shape[2])
            acc += _normalise_n(_resize(diff, out_hw))
    return acc


def _features(images: np.ndarray) -> tuple[np.ndarray, int]:
    """Images -> (h, w, n_feat * b) feature maps, feature-major (k = f * b + image):
    intensity, and for colour input the opponency maps R-G and B-Y (Itti et al. 1998, §2.1).

    Planes are contiguous (h, w * b) images, so each step is one vectorised pass.
    """
    b, h, w = images.shape[:3]
    scale = np.float32(1.0 / 255.0 if images.dtype == np.uint8 else 1.0)
    if images.ndim == 3:
        return images.transpose(1, 2, 0).astype(np.float32) * scale, 1
    x = np.ascontiguousarray(images.transpose(1, 2, 0, 3)).reshape(h, w * b, 3)
    r, g, bl = (p.astype(np.float32) * scale for p in cv2.split(x))
    intensity = (r + g + bl) * np.float32(1.0 / 3.0)
    # With r, g, b divided by I (hue decoupled from intensity): R = r - (g+b)/2 = 1.5 (r - I)/I,
    # likewise G and B; Y = (r+g)/2 - |r-g|/2 - b = (min(r, g) - b)/I; negatives set to zero.
    red = np.maximum(r - intensity, 0.0)
    green = np.maximum(g - intensity, 0.0)
    blue = np.maximum(bl - intensity, 0.0)
    yellow = np.maximum(np.minimum(r, g) - bl, 0.0)
    # Colour only where I > max(I)/10: hue is meaningless in the dark.
    peak = intensity.reshape(h * w, b).max(axis=0)
    inv = 1.0 / np.maximum(intensity, 1e-6)
    inv.reshape(h, w, b)[intensity.reshape(h, w, b) <= _DARK_FRACTION * peak] = 0.0
    # Double-opponent centre-surround is taken later as |(R-G)(c) - (R-G)(s)| (and B-Y): the
    # paper's (G-R)(s) with its sign folded in, as in the SaliencyToolbox.
    out = np.empty((h, w, 3 * b), dtype=np.float32)
    out[:, :, :b] = intensity.reshape(h, w, b)
    out[:, :, b : 2 * b] = ((red - green) * (1.5 * inv)).reshape(h, w, b)
    out[:, :, 2 * b :] = ((1.5 * blue - yellow) * inv).reshape(h, w, b)
    return out, 3


def _gabor_energy(intensity: np.ndarray) -> np.ndarray:
    """(h, w, b) intensity -> (h, w, 4b) |Gabor response| per angle (angle-major channels).

    Borders are replicated: reflected ones (OpenCV's default) mirror the structure next to
    the image edge, and on grids of identical disks that made the image corners outshine a
    colour singleton in 18 of 18 layouts, against none with replicated borders.
    """
    h, w, b = intensity.shape
    src = np.ascontiguousarray(intensity)
    out = np.empty((h, w, len(_GABOR) * b), dtype=np.float32)
    for i, kernel in enumerate(_GABOR):
        response = cv2.filter2D(src, cv2.CV_32F, kernel, borderType=cv2.BORDER_REPLICATE)
        out[:, :, i * b : (i + 1) * b] = _hwk(response, b)
    return np.abs(out, out=out)


def _saliency_chunk(images: np.ndarray) -> np.ndarray:
    b, h, w = images.shape[:3]
    colour = images.ndim == 4
    stacked, n_feat = _features(images)
    levels = _pyramid(stacked)
    out_hw = levels[OUTPUT_LEVEL].shape[:2]

    per_feature = _centre_surround_sum(levels, out_hw).reshape(*out_hw, n_feat, b)
    conspicuity = [per_feature[:, :, 0]]  # intensity: (oh, ow, b)
    if colour:
        conspicuity.append(per_feature[:, :, 1] + per_feature[:, :, 2])  # RG + BY

    # Orientation: Gabor responses of the intensity pyramid, all 4 angles as channels.
    orient_levels = {level: _gabor_energy(lv[:, :, :b]) for level, lv in levels.items()}
    orient = _normalise_n(_centre_surround_sum(orient_levels, out_hw))  # N per angle
    conspicuity.append(orient.reshape(*out_hw, len(_GABOR), b).sum(axis=2))

    sal = sum(_normalise_n(np.ascontiguousarray(cm)) for cm in conspicuity) / len(conspicuity)
    sal = _resize(np.ascontiguousarray(sal), (h, w))
    peak = sal.max(axis=(0, 1))
    sal = sal / np.where(peak > 0, peak, 1.0)
    return np.clip(sal.transpose(2, 0, 1), 0.0, 1.0).astype(np.float32)


def itti_koch_saliency_batch(images: np.ndarray) -> np.ndarray:
    """(B, H, W, 3) RGB or (B, H, W) grayscale images -> (B, H, W) float32 saliency in [0, 1].

    uint8 input is scaled by 1/255; float input is taken as already in [0, 1]. Grayscale
    images have no colour channel, so their map combines intensity and orientation only.
    """
    images = np.asarray(images)
    if images.ndim not in (3, 4) or (images.ndim == 4 and images.shape[-1] != 3):
        raise ValueError(f"expected (B, H, W) or (B, H, W, 3) images, got shape {images.shape}")
    if min(images.shape[1:3]) < 16:
        raise ValueError(f"images must be at least 16×16 for the pyramid, got {images.shape[1:3]}")
    out = np.empty(images.shape[:3], dtype=np.float32)
    for start in range(0, len(images), _BATCH):
        out[start : start + _BATCH] = _saliency_chunk(images[start : start + _BATCH])
    return out


def itti_koch_saliency(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) RGB or (H, W) grayscale image -> (H, W) float32 saliency map in [0, 1]."""
    image = np.asarray(image)
    return itti_koch_saliency_batch(image[None])[0]
