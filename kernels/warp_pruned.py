"""The ``pruned`` Warp block search: exhaustive search with exact lower-bound pruning.

After x264's exhaustive search (ESA): for any two S x S blocks,
``|sum(cur block) - sum(candidate)| <= SAD(cur block, candidate)``. The winner
is the least (SAD, rank) pair (rank as in :func:`bbme.reference.motion_rank`),
so against the best so far a candidate of higher rank must have
``SAD < best`` and one of lower rank ``SAD <= best``: a candidate whose bound
already fails that is skipped, and a SAD being summed stops as soon as its
partial sum fails it. Neither changes the result.

The search first tries motion 0 and the block's motion in the previous frame
(still in the motion map when the search starts), a likely winner in a
steady scene: the sooner the best is small, the more is pruned. Any start
gives the same result. The window sums of every frame are computed once,
when it is preprocessed (see :func:`bbme.kernels.warp_common.window_sums`),
and reused as the previous frame's candidate sums one frame later.

A confidence stream keeps the four smallest keys (SAD, rank) instead of the
best alone (:func:`match_pruned_confidence`), and both tests are made against
the fourth of them: a candidate is skipped, or its SAD abandoned, only when it
cannot be among the four best, so the four, the winner and the runner-up are
those of the exhaustive search.
"""

from __future__ import annotations

import warp as wp

from .warp_common import (KEY_NONE, Keys4, block_sad, block_sad_bounded, entry_limit, keep_four, motion_rank,
                          search_key, store_four)

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.func
def rank_of(motion: int) -> int:
    """Tie-break rank: 0, -1, +1, -2, +2, ... get 0, 1, 2, 3, 4, ..."""
    return 2 * wp.abs(motion) - wp.where(motion < 0, 1, 0)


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
    maps : (batch, 4, grid_h, grid_w) int32; plane 0 (motion, read first as the
        starting guess) and plane 1 (cost) are written.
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
    best_rank = int(0)
    guess = wp.clamp(maps[b, 0, gy, gx], -reach, reach)
    if guess != 0:
        px = x0 - guess
        if px >= 0 and px + s <= proc_w:
            if wp.abs(block_sum - prev_sums[b, gy, px]) < best:
                sad = block_sad_bounded(prev, cur, b, y0, x0, px, s, best)
                if sad < best:
                    best = sad
                    best_motion = guess
                    best_rank = rank_of(guess)
    # Visit the rest in rank order. Once best is 0, only a lower rank could still win.
    k = int(1)
    while k <= reach and (best > 0 or 2 * k - 1 < best_rank):
        for side in range(2):
            motion = wp.where(side == 0, -k, k)
            px = x0 - motion
            if motion != guess and px >= 0 and px + s <= proc_w:
                rank = 2 * k - wp.where(side == 0, 1, 0)
                # The candidate wins exactly when its SAD is below `limit`.
                limit = wp.where(rank < best_rank, best + 1, best)
                if wp.abs(block_sum - prev_sums[b, gy, px]) < limit:
                    sad = block_sad_bounded(prev, cur, b, y0, x0, px, s, limit)
                    if sad < limit:
                        best = sad
                        best_motion = motion
                        best_rank = rank
        k += 1
    maps[b, 0, gy, gx] = best_motion
    maps[b, 1, gy, gx] = best


@wp.kernel(enable_backward=False, module="unique")
def match_pruned_confidence(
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
    """:func:`match_pruned` for a confidence stream: planes 0, 1 and 4 (runner-up) written.

    A candidate enters the four best keys exactly when its SAD is below
    :func:`~bbme.kernels.warp_common.entry_limit`; the bound and the bounded
    SAD are tested against that limit. Its own module: only confidence streams
    compile it.
    """
    b, row, gx = wp.tid()
    gy = row + row0
    s = block_size
    y0 = gy * s
    x0 = gx * s
    block_sum = cur_sums[b, gy, x0]
    # Motion 0 ranks first and always lies inside the frame.
    top = keep_four(Keys4(KEY_NONE, KEY_NONE, KEY_NONE, KEY_NONE), search_key(block_sad(prev, cur, b, y0, x0, x0, s), 0))
    guess = wp.clamp(maps[b, 0, gy, gx], -reach, reach)
    if guess != 0:
        px = x0 - guess
        if px >= 0 and px + s <= proc_w:
            rank = motion_rank(guess)
            limit = entry_limit(top, rank)
            if wp.abs(block_sum - prev_sums[b, gy, px]) < limit:
                sad = block_sad_bounded(prev, cur, b, y0, x0, px, s, limit)
                if sad < limit:
                    top = keep_four(top, search_key(sad, rank))
    # The rest in rank order, while a candidate of rank 2k - 1 or more could still enter the four.
    k = int(1)
    while k <= reach and search_key(0, 2 * k - 1) < top[3]:
        for side in range(2):
            motion = wp.where(side == 0, -k, k)
            px = x0 - motion
            if motion != guess and px >= 0 and px + s <= proc_w:
                rank = 2 * k - wp.where(side == 0, 1, 0)
                limit = entry_limit(top, rank)
                if wp.abs(block_sum - prev_sums[b, gy, px]) < limit:
                    sad = block_sad_bounded(prev, cur, b, y0, x0, px, s, limit)
                    if sad < limit:
                        top = keep_four(top, search_key(sad, rank))
        k += 1
    store_four(maps, b, gy, gx, top)
