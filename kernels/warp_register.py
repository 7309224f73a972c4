"""Warp kernels of step 3b, the vertical registration of the previous frame (docs/ALGORITHM.md).

Shared by every Warp variant, before the search: both frames' row sums, the
shift chosen from them, then the previous frame copied row by row at that
shift into the buffer the search reads (the kernels of
``opencl_register.cl``, in Warp). Sums and costs are exact integers and the
shift is chosen in the reference's order, so it is
:func:`bbme.reference.vertical_shift`'s.
"""

from __future__ import annotations

import warp as wp

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.func
def shift_of_rank(k: int) -> int:
    """The shift of rank ``k`` in the order 0, -1, +1, -2, +2, ... (``reference.motion_order``)."""
    return wp.where(k % 2 == 1, -((k + 1) // 2), k // 2)


@wp.kernel
def row_sums(
    row0: int,
    proc: wp.array3d(dtype=wp.uint8),
    sums: wp.array2d(dtype=wp.int32),
    lanes: int,
):
    """``sums[b, y]`` = the sum of searched row ``y`` of processed frame ``b`` (at most 255 * PW).

    Launched over (batch, rows, 1): one thread per row (``lanes`` is unused and 1).
    """
    b, row, lane = wp.tid()
    y = row + row0
    total = int(0)
    for x in range(proc.shape[2]):
        total += int(proc[b, y, x])
    sums[b, y] = total


@wp.func
def shift_cost(previous: wp.array2d(dtype=wp.int32), current: wp.array2d(dtype=wp.int32), b: int, dy: int,
               lo: int, hi: int) -> wp.int64:
    """The cost of shift ``dy`` over rows ``lo .. hi - 1``: ``sum |current[b, y] - previous[b, y + dy]|``."""
    cost = wp.int64(0)
    for y in range(lo, hi):
        cost += wp.int64(wp.abs(current[b, y] - previous[b, y + dy]))
    return cost


@wp.kernel
def vertical_shift(
    previous: wp.array2d(dtype=wp.int32),
    current: wp.array2d(dtype=wp.int32),
    shifts: wp.array(dtype=wp.int32),
    vertical_range: int,
):
    """``shifts[b]``: the rows stream ``b``'s previous frame moves by.

    Each half of the ``n`` searched rows (top: ``D .. n // 2 - 1``, bottom:
    ``n // 2 .. n - D - 1``, ``D`` = ``vertical_range``) takes its cheapest
    shift, visited in the order 0, -1, +1, -2, +2, ... so that the first of
    equal costs wins; the shift where the halves agree, else 0. A few
    thousand additions: launched over (batch,), one thread per stream.
    """
    b = wp.tid()
    n = current.shape[1]
    half = n // 2
    top = int(0)
    bottom = int(0)
    top_cost = shift_cost(previous, current, b, 0, vertical_range, half)
    bottom_cost = shift_cost(previous, current, b, 0, half, n - vertical_range)
    for k in range(1, 2 * vertical_range + 1):
        dy = shift_of_rank(k)
        cost = shift_cost(previous, current, b, dy, vertical_range, half)
        if cost < top_cost:
            top_cost = cost
            top = dy
        cost = shift_cost(previous, current, b, dy, half, n - vertical_range)
        if cost < bottom_cost:
            bottom_cost = cost
            bottom = dy
    shifts[b] = wp.where(top == bottom, top, 0)


@wp.kernel
def register_rows(
    row0: int,
    previous: wp.array3d(dtype=wp.uint8),
    shifts: wp.array(dtype=wp.int32),
    registered: wp.array3d(dtype=wp.uint8),
    rows: int,
    lanes: int,
):
    """``registered[b, y] = previous[b, clamp(y + dy, 0, rows - 1)]`` for the searched rows.

    Launched over (batch, rows, lanes), pixels strided by ``lanes`` (one thread per pixel on a
    GPU, per row on the CPU); ``dy`` is ``shifts[b]``.
    """
    b, row, lane = wp.tid()
    y = row + row0
    source = wp.clamp(y + shifts[b], 0, rows - 1)
    width = previous.shape[2]
    x = lane
    while x < width:
        registered[b, y, x] = previous[b, source, x]
        x += lanes
