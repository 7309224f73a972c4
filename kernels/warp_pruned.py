"""The ``pruned`` Warp block search: exhaustive search with exact lower-bound pruning.

After x264's exhaustive search (ESA): for any two S x S blocks,
``|sum(cur block) - sum(candidate)| <= SAD(cur block, candidate)``. Candidates
are visited in tie-break order, so each one ranks after the best found so far
and can only win with ``SAD < best``; a candidate whose bound is already
``>= best`` is skipped, and a SAD being summed stops as soon as its partial
sum reaches ``best``. Neither changes the result. The window sums of every
frame are computed once, when it is preprocessed (see
:func:`bbme.kernels.warp_common.window_sums`), and reused as the previous
frame's candidate sums one frame later.
"""

from __future__ import annotations

import warp as wp

from .warp_common import block_sad, block_sad_bounded

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.kernel
def match_pruned(
    row0: int,
    prev: wp.array3d(dtype=wp.uint8),
    cur: wp.array3d(dtype=wp.uint8),
    prev_sums: wp.array3d(dtype=wp.int32),
    cur_sums: wp.array3d(dtype=wp.int32),
    maps: wp.array4d(dtype=wp.int32),
    block_size: int,
    reach: int,
    proc_w: int,
):
    """Pruned exhaustive search of block (gy, gx) of stream ``b``.

    prev, cur : (batch, PH, PW) uint8 processed frames.
    prev_sums, cur_sums : (batch, grid_h, PW - S + 1) int32 window sums of each frame.
    maps : (batch, 4, grid_h, grid_w) int32; planes 0 (motion) and 1 (cost) are written.
    reach : min(R, PW - S).
    """
    b, row, gx = wp.tid()
    gy = row + row0
    s = block_size
    y0 = gy * s
    x0 = gx * s
    block_sum = cur_sums[b, gy, x0]
    # Motion 0 ranks first and always lies inside the frame.
    best = block_sad(prev, cur, b, y0, x0, x0, s)
    best_motion = int(0)
    k = int(1)
    # Once best is 0 nothing can be strictly smaller.
    while k <= reach and best > 0:
        for side in range(2):
            motion = wp.where(side == 0, -k, k)
            px = x0 - motion
            if px >= 0 and px + s <= proc_w:
                bound = wp.abs(block_sum - prev_sums[b, gy, px])
                if bound < best:
                    sad = block_sad_bounded(prev, cur, b, y0, x0, px, s, best)
                    if sad < best:
                        best = sad
                        best_motion = motion
        k += 1
    maps[b, 0, gy, gx] = best_motion
    maps[b, 1, gy, gx] = best
