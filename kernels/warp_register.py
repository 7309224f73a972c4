"""Warp kernels of step 3b, the vertical registration of the previous frame (docs/ALGORITHM.md).

Shared by every Warp variant: the current frame's row sums right after its
preprocessing; before the search, the cost of every shift for each half of
the searched rows, then the previous frame copied row by row at the chosen
shift into the buffer the search reads. Sums and costs are exact integers
and the shift is chosen in the reference's order, so it is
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


@wp.kernel
def shift_costs(
    previous: wp.array2d(dtype=wp.int32),
    current: wp.array2d(dtype=wp.int32),
    costs: wp.array3d(dtype=wp.int64),
    vertical_range: int,
):
    """``costs[b, part, k]``: how badly the row sums of the top (part 0: rows D .. n // 2 - 1) or the
    bottom half (part 1: rows n // 2 .. n - D - 1) disagree at the shift of rank ``k``.

    Launched over (batch, 2, 2 * D + 1); ``n`` is the searched rows, ``D`` ``vertical_range``.
    """
    b, part, k = wp.tid()
    n = current.shape[1]
    half = n // 2
    lo = wp.where(part == 0, vertical_range, half)
    hi = wp.where(part == 0, half, n - vertical_range)
    dy = shift_of_rank(k)
    cost = wp.int64(0)
    for y in range(lo, hi):
        cost += wp.int64(wp.abs(current[b, y] - previous[b, y + dy]))
    costs[b, part, k] = cost


@wp.func
def chosen_shift(costs: wp.array3d(dtype=wp.int64), b: int) -> int:
    """Each half's cheapest shift, the first (lowest rank) of equal costs; where they agree that one, else 0."""
    shifts = costs.shape[2]
    top = int(0)
    bottom = int(0)
    for k in range(1, shifts):
        if costs[b, 0, k] < costs[b, 0, top]:
            top = k
        if costs[b, 1, k] < costs[b, 1, bottom]:
            bottom = k
    return wp.where(top == bottom, shift_of_rank(top), 0)


@wp.kernel
def register_rows(
    row0: int,
    previous: wp.array3d(dtype=wp.uint8),
    costs: wp.array3d(dtype=wp.int64),
    registered: wp.array3d(dtype=wp.uint8),
    rows: int,
    lanes: int,
):
    """``registered[b, y] = previous[b, clamp(y + dy, 0, rows - 1)]`` for the searched rows.

    Launched over (batch, rows, lanes), pixels strided by ``lanes`` (one thread per pixel on a
    GPU, per row on the CPU); each thread reads the stream's few costs to find ``dy``.
    """
    b, row, lane = wp.tid()
    y = row + row0
    source = wp.clamp(y + chosen_shift(costs, b), 0, rows - 1)
    width = previous.shape[2]
    x = lane
    while x < width:
        registered[b, y, x] = previous[b, source, x]
        x += lanes
