"""Warp kernels shared by the Warp variants: preprocessing, block sums, SAD functions.

The kernels take a leading ``row0`` argument and are launched over
``(batch, rows, lanes)``: the launch covers output rows ``row0 .. row0 +
rows - 1``, so it can be split into bands of rows (the ``split`` variant runs
bands from several host threads), and ``lanes`` threads share each row,
striding along it. Everything is integer arithmetic, bit-exact with
:mod:`bbme.reference`.
"""

from __future__ import annotations

import warp as wp

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

# BT.601 weights in 14-bit fixed point for (B, G, R), as in bbme.reference.GREY_WEIGHTS.
GREY_B = wp.constant(1868)
GREY_G = wp.constant(9617)
GREY_R = wp.constant(4899)
GREY_ROUND = wp.constant(8192)  # 2**13: round half up before the shift
GREY_SHIFT = wp.constant(14)

#: Largest int32, the "no candidate yet" cost (every real SAD is smaller).
INT32_MAX = wp.constant(2147483647)


@wp.func
def grey_at(frames: wp.array4d(dtype=wp.uint8), b: int, y: int, x: int, channels: int) -> int:
    """Grey level of input pixel (y, x) of stream ``b``: BGR to luma, or the value itself."""
    if channels == 1:
        return int(frames[b, y, x, 0])
    blue = int(frames[b, y, x, 0])
    green = int(frames[b, y, x, 1])
    red = int(frames[b, y, x, 2])
    return (GREY_B * blue + GREY_G * green + GREY_R * red + GREY_ROUND) >> GREY_SHIFT


@wp.kernel
def preprocess(
    row0: int,
    frames: wp.array4d(dtype=wp.uint8),
    out: wp.array3d(dtype=wp.uint8),
    channels: int,
    scale: int,
    lanes: int,
):
    """Steps 1-2 fused: grey then box-downscale.

    frames : (batch, H, W, channels) uint8, BGR or grey (channels 1).
    out : (batch, H // scale, W // scale) uint8.
    Launched over (batch, rows, lanes): thread ``lane`` of an output row
    computes pixels ``lane, lane + lanes, ...`` (adjacent threads, adjacent
    pixels on a GPU; one thread per row on the CPU, where each thread costs
    an index computation). The rounding is (sum + scale*scale // 2) //
    (scale*scale), as in the reference.
    """
    b, row, lane = wp.tid()
    y = row + row0
    width = out.shape[2]
    area = scale * scale
    x = lane
    while x < width:
        if scale == 1:
            out[b, y, x] = wp.uint8(grey_at(frames, b, y, x, channels))
        else:
            total = int(0)
            for dy in range(scale):
                for dx in range(scale):
                    total += grey_at(frames, b, y * scale + dy, x * scale + dx, channels)
            out[b, y, x] = wp.uint8((total + area // 2) // area)
        x += lanes


@wp.kernel
def column_sums(
    row0: int,
    proc: wp.array3d(dtype=wp.uint8),
    out: wp.array3d(dtype=wp.int32),
    block_size: int,
    lanes: int,
):
    """Per block row ``gy`` and pixel column ``x``: the sum of the block row's ``S`` pixels in that column.

    proc : (batch, PH, PW) uint8; out : (batch, grid_h, PW) int32.
    Launched over (batch, block rows, lanes), columns strided by ``lanes``.
    """
    b, row, lane = wp.tid()
    gy = row + row0
    y0 = gy * block_size
    width = out.shape[2]
    x = lane
    while x < width:
        total = int(0)
        for dy in range(block_size):
            total += int(proc[b, y0 + dy, x])
        out[b, gy, x] = total
        x += lanes


@wp.kernel
def window_sums(
    row0: int,
    columns: wp.array3d(dtype=wp.int32),
    out: wp.array3d(dtype=wp.int32),
    block_size: int,
    lanes: int,
):
    """Sum of the S x S window whose left column is ``x`` in block row ``gy``.

    columns : (batch, grid_h, PW) int32 from :func:`column_sums`;
    out : (batch, grid_h, PW - S + 1) int32, at most 255 * S * S so it fits int32.
    Launched over (batch, block rows, lanes), windows strided by ``lanes``.
    """
    b, row, lane = wp.tid()
    gy = row + row0
    width = out.shape[2]
    x = lane
    while x < width:
        total = int(0)
        for dx in range(block_size):
            total += columns[b, gy, x + dx]
        out[b, gy, x] = total
        x += lanes


@wp.func
def block_sad(
    prev: wp.array3d(dtype=wp.uint8),
    cur: wp.array3d(dtype=wp.uint8),
    b: int,
    y0: int,
    cur_x: int,
    prev_x: int,
    block_size: int,
) -> int:
    """SAD of the S x S block of ``cur`` at (y0, cur_x) and that of ``prev`` at (y0, prev_x)."""
    total = int(0)
    for dy in range(block_size):
        y = y0 + dy
        for dx in range(block_size):
            total += wp.abs(int(cur[b, y, cur_x + dx]) - int(prev[b, y, prev_x + dx]))
    return total


@wp.func
def block_sad_bounded(
    prev: wp.array3d(dtype=wp.uint8),
    cur: wp.array3d(dtype=wp.uint8),
    b: int,
    y0: int,
    cur_x: int,
    prev_x: int,
    block_size: int,
    bound: int,
) -> int:
    """Like :func:`block_sad`, but stops after the first row where the partial sum reaches ``bound``.

    The result is exact when it is below ``bound``; otherwise it is some value
    ``>= bound``, enough for a caller that only accepts ``sad < bound``.
    """
    total = int(0)
    for dy in range(block_size):
        y = y0 + dy
        for dx in range(block_size):
            total += wp.abs(int(cur[b, y, cur_x + dx]) - int(prev[b, y, prev_x + dx]))
        if total >= bound:
            return total
    return total
