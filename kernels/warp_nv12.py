"""NV12 (a hardware decoder's output) to BGR on the device, as OpenCV's ``COLOR_YUV2BGR_NV12`` computes it.

NV12 is a (H, W) luma plane followed by a (H / 2, W) plane of interleaved
U, V samples, one pair per 2x2 pixels. The conversion is ITU-R BT.601 with
limited range in OpenCV's 20-bit fixed point (``color_yuv.simd.hpp``), so
that decoding on the GPU gives the frames a CPU decode converted by OpenCV
would: with ``y = max(Y - 16, 0) * CY``, ``u = U - 128``, ``v = V - 128``,

    R = sat((y + 2**19 + CVR * v) >> 20)
    G = sat((y + 2**19 + CVG * v + CUG * u) >> 20)
    B = sat((y + 2**19 + CUB * u) >> 20)
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})

CY = wp.constant(1220542)
CUB = wp.constant(2116026)
CUG = wp.constant(-409993)
CVG = wp.constant(-852492)
CVR = wp.constant(1673527)
ROUND = wp.constant(1 << 19)
SHIFT = wp.constant(20)


@wp.func
def saturate(value: int) -> wp.uint8:
    return wp.uint8(wp.clamp(value, 0, 255))


@wp.kernel
def nv12_to_bgr(nv12: wp.array2d(dtype=wp.uint8), bgr: wp.array3d(dtype=wp.uint8)):
    """One thread per pixel. nv12 : (H * 3 / 2, W) uint8 (any row pitch); bgr : (H, W, 3) uint8."""
    y, x = wp.tid()
    height = bgr.shape[0]
    luma = wp.max(int(nv12[y, x]) - 16, 0) * CY
    row = height + y / 2
    column = (x / 2) * 2
    u = int(nv12[row, column]) - 128
    v = int(nv12[row, column + 1]) - 128
    bgr[y, x, 0] = saturate((luma + ROUND + CUB * u) >> SHIFT)
    bgr[y, x, 1] = saturate((luma + ROUND + CVG * v + CUG * u) >> SHIFT)
    bgr[y, x, 2] = saturate((luma + ROUND + CVR * v) >> SHIFT)
