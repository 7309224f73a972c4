"""Warp kernels shared by the Warp variants: preprocessing, block sums, SAD functions, and for
confidence streams the texture kernel and the search keys of the runner-up.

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


# -- match confidence (docs/ALGORITHM.md steps 4b and 4c), for confidence streams only --------

#: Planes of the maps array that a confidence stream adds after motion, cost, mask and motion image.
SECOND_PLANE = wp.constant(4)
TEXTURE_PLANE = wp.constant(5)
VERTICAL_TEXTURE_PLANE = wp.constant(6)

#: The four smallest packed search keys of a block so far, smallest first. A key is
#: ``(SAD << 32) | rank`` in int64 (SADs are below 2**31, ranks below 2**32), so that of two
#: candidates the smaller key is the one the search prefers, the smaller (SAD, rank); keys of
#: distinct candidates differ, so every ordering of them is strict and exact.
Keys4 = wp.types.vector(length=4, dtype=wp.int64)
#: "No candidate": above every real key.
KEY_NONE = wp.constant(wp.int64(2**63 - 1))
KEY_SHIFT = wp.constant(wp.int64(32))
KEY_RANK_MASK = wp.constant(wp.int64(2**32 - 1))
#: Step 4b's "no candidate more than one pixel from the winner" (bbme.reference.NO_RUNNER_UP).
NO_RUNNER_UP = INT32_MAX


@wp.func
def motion_rank(motion: int) -> int:
    """Tie-break rank (bbme.reference.motion_rank): 0, -1, +1, -2, +2, ... get 0, 1, 2, 3, 4, ..."""
    return 2 * wp.abs(motion) - wp.where(motion < 0, 1, 0)


@wp.func
def search_key(sad: int, rank: int) -> wp.int64:
    return (wp.int64(sad) << KEY_SHIFT) | wp.int64(rank)


@wp.func
def key_sad(key: wp.int64) -> int:
    return int(key >> KEY_SHIFT)


@wp.func
def key_motion(key: wp.int64) -> int:
    """The motion of a key's rank: the inverse of :func:`motion_rank`."""
    rank = int(key & KEY_RANK_MASK)
    magnitude = (rank + 1) // 2
    return wp.where(rank % 2 == 1, -magnitude, magnitude)


@wp.func
def keep_four(top: Keys4, key: wp.int64) -> Keys4:
    """``top`` with ``key`` inserted in order, the largest of the five dropped; branch-free."""
    return Keys4(wp.min(top[0], key), wp.min(top[1], wp.max(top[0], key)),
                 wp.min(top[2], wp.max(top[1], key)), wp.min(top[3], wp.max(top[2], key)))


@wp.func
def entry_limit(top: Keys4, rank: int) -> int:
    """The SAD below which a candidate of ``rank`` would be among the four best keys of ``top``."""
    if top[3] == KEY_NONE:
        return INT32_MAX
    return key_sad(top[3]) + wp.where(rank < int(top[3] & KEY_RANK_MASK), 1, 0)


@wp.func
def runner_up_of_four(top: Keys4) -> int:
    """Step 4b from a block's four best keys: the SAD of the first after the winner whose motion lies
    more than one pixel from the winner's. Every candidate better than the best such one is the
    winner or one of its two neighbours, so the best such one is among the four."""
    winner = key_motion(top[0])
    for k in range(1, 4):
        if top[k] != KEY_NONE:
            if wp.abs(key_motion(top[k]) - winner) > 1:
                return key_sad(top[k])
    return NO_RUNNER_UP


@wp.func
def store_four(maps: wp.array4d(dtype=wp.int32), b: int, gy: int, gx: int, top: Keys4):
    """Motion, cost and runner-up of block (gy, gx) of stream ``b`` from its four best keys."""
    maps[b, 0, gy, gx] = key_motion(top[0])
    maps[b, 1, gy, gx] = key_sad(top[0])
    maps[b, SECOND_PLANE, gy, gx] = runner_up_of_four(top)


@wp.kernel(enable_backward=False, module="unique")
def texture(
    row0: int,
    proc: wp.array3d(dtype=wp.uint8),
    maps: wp.array4d(dtype=wp.int32),
    block_size: int,
    lanes: int,
):
    """Step 4c: per block, the sum over its rows of ``|p[x + 1] - p[x]|`` for its S - 1 pairs of adjacent
    pixels (plane 5), and over its columns of ``|p[y + 1] - p[y]|`` for its S - 1 pairs (plane 6).

    proc : (batch, PH, PW) uint8, the current processed frame; maps : (batch, 7, grid_h,
    grid_w) int32, planes 5 and 6 written. Launched over (batch, block rows, lanes), blocks strided by
    ``lanes``. Its own module: only confidence streams compile it.
    """
    b, row, lane = wp.tid()
    gy = row + row0
    y0 = gy * block_size
    grid_w = maps.shape[3]
    gx = lane
    while gx < grid_w:
        x0 = gx * block_size
        total = int(0)
        vertical = int(0)
        for dy in range(block_size):
            y = y0 + dy
            for dx in range(block_size - 1):
                total += wp.abs(int(proc[b, y, x0 + dx + 1]) - int(proc[b, y, x0 + dx]))
            if dy + 1 < block_size:
                for dx in range(block_size):
                    vertical += wp.abs(int(proc[b, y + 1, x0 + dx]) - int(proc[b, y, x0 + dx]))
        maps[b, TEXTURE_PLANE, gy, gx] = total
        maps[b, VERTICAL_TEXTURE_PLANE, gy, gx] = vertical
        gx += lanes
