"""The ``tiled`` Warp block search: block rows and search strip staged in shared memory.

One thread block handles ``chunk`` consecutive blocks of one block row of one
stream. It loads the S rows of the current frame under those blocks, and the
strip of the previous frame that all their candidates can reach, into
shared-memory tiles once; each thread then searches one block reading only
the tiles. Tile shapes must be compile-time constants, so a kernel is built
(and compiled once, then cached) per (S, chunk, strip width).

On the CPU Warp runs one lane per thread block, so the same kernel runs there
with the one lane searching every block of the chunk in turn.

For a confidence stream (a compile-time switch, so the other streams' kernel
holds none of it) each thread keeps its block's four smallest keys (SAD,
rank) of every candidate instead of the best alone: the winner is the first,
the runner-up the first of the others more than one pixel from it (see
:func:`bbme.kernels.warp_common.runner_up_of_four`), both exact.
"""

from __future__ import annotations

from functools import lru_cache

import warp as wp

from .warp_common import INT32_MAX, KEY_NONE, Keys4, keep_four, search_key, store_four

#: Shared memory one thread block may use for its two tiles, in bytes (below
#: the 48 KiB every CUDA device allows without opting in, leaving room for
#: two resident blocks per multiprocessor).
SHARED_BUDGET = 32 * 1024


def tile_bytes(block_size: int, chunk: int, strip_width: int) -> int:
    """Shared memory of the two uint8 tiles of :func:`match_tiled_kernel`."""
    return block_size * (chunk * block_size) + block_size * strip_width


def tile_layout(block_size: int, reach: int, proc_w: int, grid_w: int, max_chunk: int = 64):
    """Choose ``(chunk, strip_width)`` for a geometry, or ``None`` if even one block does not fit.

    ``chunk`` blocks per thread block, at most ``max_chunk`` and ``grid_w``,
    the largest whose tiles fit :data:`SHARED_BUDGET`. The strip spans the
    chunk's pixels plus ``reach`` on each side, but never more than the frame.
    """
    for chunk in range(min(max_chunk, grid_w), 0, -1):
        strip = min(chunk * block_size + 2 * reach, proc_w)
        if tile_bytes(block_size, chunk, strip) <= SHARED_BUDGET:
            return chunk, strip
    return None


@lru_cache(maxsize=None)
def match_tiled_kernel(block_size: int, chunk: int, strip_width: int, confidence: bool = False):
    """The tiled search kernel for S = ``block_size``, ``chunk`` blocks per thread block.

    Launch with ``wp.launch_tiled(kernel, dim=(batch, grid_h, ceil(grid_w / chunk)), ...)``.
    With ``confidence`` it also writes the runner-up (plane 4).
    """
    CONFIDENCE = bool(confidence)
    S = block_size
    CHUNK = chunk
    CUR_W = chunk * block_size
    STRIP_W = strip_width

    @wp.kernel(enable_backward=False, module="unique")
    def match_tiled(
        prev: wp.array3d(dtype=wp.uint8),
        cur: wp.array3d(dtype=wp.uint8),
        maps: wp.array4d(dtype=wp.int32),
        block_size: int,
        reach: int,
        proc_w: int,
        grid_w: int,
    ):
        """prev, cur : (batch, PH, PW) uint8; maps : (batch, 4, grid_h, grid_w) int32 (planes 0, 1 written).

        ``block_size`` repeats S as a run-time value: loops over it are then
        not unrolled S * S times, which would make compiling very slow.
        """
        b, gy, part, lane = wp.tid()
        y0 = gy * S
        c0 = part * CHUNK
        # Clamped so the strip stays inside the frame: every candidate of the
        # chunk's blocks still lies within it (see tile_layout), and no
        # negative offset reaches tile_load.
        strip_x = wp.clamp(c0 * S - reach, 0, proc_w - STRIP_W)
        cur_tile = wp.tile_load(cur, shape=(1, S, CUR_W), offset=(b, y0, c0 * S), storage="shared")
        prev_tile = wp.tile_load(prev, shape=(1, S, STRIP_W), offset=(b, y0, strip_x), storage="shared")
        i = lane
        while i < CHUNK:
            gx = c0 + i
            if gx < grid_w:
                x0 = gx * S
                cx = i * S  # the block's column in cur_tile
                best = INT32_MAX
                best_motion = int(0)
                if wp.static(CONFIDENCE):
                    top = Keys4(KEY_NONE, KEY_NONE, KEY_NONE, KEY_NONE)
                for k in range(reach + 1):
                    for side in range(2):
                        if k > 0 or side == 0:
                            motion = wp.where(side == 0, -k, k)
                            px = x0 - motion
                            if px >= 0 and px + block_size <= proc_w:
                                sx = px - strip_x  # the candidate's column in prev_tile
                                sad = int(0)
                                for dy in range(block_size):
                                    for dx in range(block_size):
                                        sad += wp.abs(int(cur_tile[0, dy, cx + dx]) - int(prev_tile[0, dy, sx + dx]))
                                if wp.static(CONFIDENCE):
                                    top = keep_four(top, search_key(sad, 2 * k - wp.where(side == 0 and k > 0, 1, 0)))
                                else:
                                    if sad < best:
                                        best = sad
                                        best_motion = motion
                if wp.static(CONFIDENCE):
                    store_four(maps, b, gy, gx, top)
                else:
                    maps[b, 0, gy, gx] = best_motion
                    maps[b, 1, gy, gx] = best
            i += wp.block_dim()

    return match_tiled
