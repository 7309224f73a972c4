"""The ``naive`` Warp block search: one thread per (stream, block), reading global memory."""

from __future__ import annotations

import warp as wp

from .warp_common import INT32_MAX, block_sad

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.kernel
def match_naive(
    row0: int,
    prev: wp.array3d(dtype=wp.uint8),
    cur: wp.array3d(dtype=wp.uint8),
    maps: wp.array4d(dtype=wp.int32),
    block_size: int,
    reach: int,
    proc_w: int,
):
    """Exhaustive horizontal search of block (gy, gx) of stream ``b``.

    prev, cur : (batch, PH, PW) uint8 processed frames.
    maps : (batch, 4, grid_h, grid_w) int32; planes 0 (motion) and 1 (cost) are written.
    reach : min(R, PW - S); larger offsets can never lie inside the frame.

    Candidates are visited in tie-break order (motion 0, -1, +1, -2, +2, ...)
    and only a strictly smaller SAD replaces the best, so the lowest-rank
    motion wins ties, as in :func:`bbme.reference.block_match`.
    """
    b, row, gx = wp.tid()
    gy = row + row0
    s = block_size
    y0 = gy * s
    x0 = gx * s
    best = INT32_MAX
    best_motion = int(0)
    for k in range(reach + 1):
        for side in range(2):
            if k > 0 or side == 0:
                motion = wp.where(side == 0, -k, k)
                px = x0 - motion  # the candidate's left column, x0 + d with d = -motion
                if px >= 0 and px + s <= proc_w:
                    sad = block_sad(prev, cur, b, y0, x0, px, s)
                    if sad < best:
                        best = sad
                        best_motion = motion
    maps[b, 0, gy, gx] = best_motion
    maps[b, 1, gy, gx] = best
