"""Block-weighted input convolution: `conv(upsample_nearest(w, s) * x)` without the upsampling.

Weighted fusion multiplies the RGB input by per-pixel weights from a gaze processor run at
1/s resolution. When the weights are upsampled by nearest neighbour and `s` is the stride of
the backbone's first convolution (padding 0, kernel a multiple of `s`: NatureCNN's conv1 is
8x8, stride 4), the weights are constant on exactly the s x s blocks that conv1 strides over.
With `x` laid out space-to-depth, (B, H/s, W/s, C*s*s), the per-block weights become
per-position weights of a *stride-1* convolution with a (k/s x k/s) kernel over C*s*s
channels, the same kernel reshaped. The result and every gradient are the same (to float
rounding) as the direct form, and the gradient with respect to `w` no longer needs the
full-resolution upsampling backward and strided input gradient of conv1.

On oneDNN (fp32, channels_last, a PPO minibatch at 84 x 84 with a NatureCNN policy) this form
made the whole update step faster than the direct form with either upsampling
(`python -m gazebench.bench.gaze_cost` breaks the cost down).
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F


def block_weighting_fits(conv: nn.Conv2d, stride: int, resolution: int) -> bool:
    """Whether `block_weighted_conv(x, w, conv)` is exact for weights pooled by `stride`."""
    k = conv.kernel_size
    return (
        stride > 1
        and conv.stride == (stride, stride)
        and k[0] == k[1]
        and k[0] % stride == 0
        and conv.padding in ((0, 0), "valid")
        and conv.dilation == (1, 1)
        and conv.groups == 1
        and resolution % stride == 0
    )


def block_weighted_conv(x: torch.Tensor, w: torch.Tensor, conv: nn.Conv2d) -> torch.Tensor:
    """`conv(F.interpolate(w, scale_factor=s, mode="nearest") * x)`, where `s` is the conv's
    stride, `x` is (B, C, H, W) and `w` is (B, C, H/s, W/s) (see the module docstring)."""
    s = conv.stride[0]
    b, c, h, width = x.shape
    hb, wb = h // s, width // s
    if w.shape != (b, c, hb, wb):
        raise ValueError(f"weights {tuple(w.shape)} do not match {(b, c, hb, wb)}")
    # (B, hb, wb, C, s, s) contiguous, viewed as (B, C*s*s, hb, wb): channels_last, which oneDNN
    # prefers (faster than F.pixel_unshuffle's contiguous output). The
    # channel index is c*s*s + u*s + v, as in pixel_unshuffle.
    blocks = x.permute(0, 2, 3, 1).reshape(b, hb, s, wb, s, c).permute(0, 1, 3, 5, 2, 4)
    w_blocks = w.permute(0, 2, 3, 1).reshape(b, hb, wb, c, 1, 1)
    weighted = (blocks.contiguous() * w_blocks).reshape(b, hb, wb, c * s * s).permute(0, 3, 1, 2)
    out_ch, kb = conv.out_channels, conv.kernel_size[0] // s
    kernel = (
        conv.weight.reshape(out_ch, c, kb, s, kb, s)
        .permute(0, 1, 3, 5, 2, 4)
        .reshape(out_ch, c * s * s, kb, kb)
    )
    return F.conv2d(weighted, kernel, conv.bias)
