"""The ``naive`` Warp block search: one thread per (stream, block), reading global memory."""

from __future__ import annotations

import warp as wp

from .warp_common import INT32_MAX, KEY_NONE, Keys4, block_sad, keep_four, search_key, store_four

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


@wp.kernel(enable_backward=False, module="unique")
def match_naive_confidence(
    row0: int,
    prev: wp.array3d(dtype=wp.uint8),
    cur: wp.array3d(dtype=wp.uint8),
    maps: wp.array4d(dtype=wp.int32),
    block_size: int,
    reach: int,
    proc_w: int,
):
    """:func:`match_naive` for a confidence stream: planes 0 (motion), 1 (cost) and 4 (runner-up) written.

    Every candidate's key enters the block's four best (``keep_four``), so the
    four are exact; the winner is the first, the runner-up the first of the
    others more than one pixel from it. Its own module: only confidence
    streams compile it.
    """
    b, row, gx = wp.tid()
    gy = row + row0
    s = block_size
    y0 = gy * s
    x0 = gx * s
    top = Keys4(KEY_NONE, KEY_NONE, KEY_NONE, KEY_NONE)
    for k in range(reach + 1):
        for side in range(2):
            if k > 0 or side == 0:
                motion = wp.where(side == 0, -k, k)
                px = x0 - motion
                if px >= 0 and px + s <= proc_w:
                    rank = 2 * k - wp.where(side == 0 and k > 0, 1, 0)
                    top = keep_four(top, search_key(block_sad(prev, cur, b, y0, x0, px, s), rank))
    store_four(maps, b, gy, gx, top)
