"""The NumPy reference: the specification of every pipeline step.

Each function is one step of ``docs/ALGORITHM.md``, written for clarity. Every
kernel backend must reproduce these results bit for bit: all arithmetic is on
integers and the one tie-break of the block search is stated in
:func:`motion_rank`.
"""

from __future__ import annotations

import numpy as np

from .params import Geometry
from .result import Obstacle

__all__ = [
    "GREY_WEIGHTS", "to_grey", "downscale", "preprocess", "motion_order", "motion_rank",
    "searched_rows", "row_sums", "shift_costs", "vertical_shift", "register_rows",
    "registered_previous",
    "block_match", "runner_up", "texture", "vertical_texture", "NO_RUNNER_UP", "magnitude_image", "histogram", "peak_threshold", "column_extents",
    "find_obstacles", "reduce",
]

#: BT.601 luma weights in 14-bit fixed point for (B, G, R); they sum to 2**14.
#: Grey = (1868*B + 9617*G + 4899*R + 2**13) >> 14, OpenCV's own integer formula.
GREY_WEIGHTS = (1868, 9617, 4899)
GREY_SHIFT = 14


def to_grey(frame: np.ndarray) -> np.ndarray:
    """(H, W) uint8 unchanged, or (H, W, 3) BGR uint8 to (H, W) grey uint8."""
    if frame.ndim == 2:
        return frame.copy()
    bgr = frame.astype(np.int32)
    wb, wg, wr = GREY_WEIGHTS
    luma = wb * bgr[..., 0] + wg * bgr[..., 1] + wr * bgr[..., 2]
    return ((luma + (1 << (GREY_SHIFT - 1))) >> GREY_SHIFT).astype(np.uint8)


def downscale(grey: np.ndarray, scale: int) -> np.ndarray:
    """Box-average ``scale x scale`` cells, rounding half up.

    The frame is first cropped to a multiple of ``scale`` from the top-left.
    Returns (H // scale, W // scale) uint8.
    """
    if scale == 1:
        return grey.copy()
    h, w = grey.shape[0] // scale, grey.shape[1] // scale
    cells = grey[: h * scale, : w * scale].astype(np.int32).reshape(h, scale, w, scale)
    area = scale * scale
    return ((cells.sum(axis=(1, 3)) + area // 2) // area).astype(np.uint8)


def preprocess(frame: np.ndarray, scale: int) -> np.ndarray:
    """Steps 1 and 2: grey, then downscale."""
    return downscale(to_grey(frame), scale)


def motion_rank(motion: int) -> int:
    """Tie-break rank of a motion: 0, -1, +1, -2, +2, ... get ranks 0, 1, 2, 3, 4, ...

    Among candidates of equal SAD the one of smallest rank wins: the smaller
    ``|motion|``, and of ``+m`` and ``-m`` the negative one.
    """
    return 2 * abs(motion) - (1 if motion < 0 else 0)


def motion_order(search_range: int) -> list[int]:
    """All motions -R..R in increasing :func:`motion_rank`."""
    order = [0]
    for m in range(1, search_range + 1):
        order += [-m, m]
    return order


def searched_rows(height: int, block_size: int) -> int:
    """Rows of a processed frame of ``height`` rows that the block search reads: whole block rows."""
    return height // block_size * block_size


def row_sums(frame: np.ndarray, rows: int) -> np.ndarray:
    """Step 3b: the sum of each of the first ``rows`` rows of a processed frame, (rows,) int64."""
    return frame[:rows].astype(np.int64).sum(axis=1)


def shift_costs(prev_sums: np.ndarray, cur_sums: np.ndarray, vertical_range: int) -> np.ndarray:
    """Step 3b: per half of the searched rows and per shift, how badly the row sums disagree.

    Returns (2, 2 * D + 1) int64, ``D = vertical_range``: row 0 the top half
    ``D <= y < n // 2``, row 1 the bottom half ``n // 2 <= y < n - D``
    (``n`` searched rows), column ``k`` the shift ``motion_order(D)[k]``::

        cost[half, k] = sum over the half's rows y of |cur_sums[y] - prev_sums[y + dy_k]|

    The margins of ``D`` rows keep every ``y + dy`` inside the frame; a half
    with no rows costs 0 at every shift.
    """
    n, half = len(cur_sums), len(cur_sums) // 2
    costs = np.zeros((2, 2 * vertical_range + 1), np.int64)
    for h, (lo, hi) in enumerate(((vertical_range, half), (half, n - vertical_range))):
        for k, dy in enumerate(motion_order(vertical_range)):
            if hi > lo:
                costs[h, k] = np.abs(cur_sums[lo:hi] - prev_sums[lo + dy:hi + dy]).sum()
    return costs


def vertical_shift(costs: np.ndarray) -> int:
    """Step 3b: the rows the previous frame moves by, from :func:`shift_costs`.

    Each half's shift is its cheapest, the smaller :func:`motion_rank` winning
    ties; where the two halves agree that is the shift, else 0 (a nod moves
    both halves alike, driving forward moves them apart).
    """
    order = motion_order((costs.shape[1] - 1) // 2)
    top, bottom = (order[int(np.argmin(costs[h]))] for h in (0, 1))  # argmin: the first, lowest rank
    return top if top == bottom else 0


def register_rows(prev: np.ndarray, dy: int, rows: int) -> np.ndarray:
    """Step 3b: ``prev`` with its first ``rows`` rows read ``dy`` rows further down, the edge rows repeated.

    ``out[y] = prev[clamp(y + dy, 0, rows - 1)]`` for ``y < rows``; the rows
    below ``rows``, which no search reads, unchanged. A new array.
    """
    out = prev.copy()
    out[:rows] = prev[np.clip(np.arange(rows) + dy, 0, rows - 1)]
    return out


def registered_previous(prev: np.ndarray, cur: np.ndarray, block_size: int, vertical_range: int) -> np.ndarray:
    """Step 3b whole: ``prev`` moved vertically onto ``cur`` (``prev`` itself when ``vertical_range`` is 0)."""
    if vertical_range == 0:
        return prev
    rows = searched_rows(cur.shape[0], block_size)
    dy = vertical_shift(shift_costs(row_sums(prev, rows), row_sums(cur, rows), vertical_range))
    return register_rows(prev, dy, rows)


def block_match(prev: np.ndarray, cur: np.ndarray, block_size: int, search_range: int):
    """Exhaustive horizontal block search (step 4).

    Parameters
    ----------
    prev, cur : (H, W) uint8
        Previous and current processed grey frames.
    block_size : int
        S; the grid is (H // S, W // S) blocks from the top-left corner.
    search_range : int
        R; offsets d in [-R, R], a candidate counting only when it lies wholly
        inside ``prev``.

    Returns
    -------
    motion : (H // S, W // S) int32
        ``-d`` of the best candidate: how far the block's content moved from
        ``prev`` to ``cur``, positive to the right.
    cost : (H // S, W // S) int32
        The best candidate's sum of absolute differences.
    """
    s = block_size
    height, width = cur.shape
    gh, gw = height // s, width // s
    cur_blocks = cur[: gh * s, : gw * s].astype(np.int32).reshape(gh, s, gw, s)
    prev_rows = prev[: gh * s].astype(np.int32)
    block_x = np.arange(gw) * s
    pixel = np.arange(s)

    best_cost = np.full((gh, gw), np.iinfo(np.int32).max, dtype=np.int64)
    best_motion = np.zeros((gh, gw), dtype=np.int32)
    # Visiting candidates in tie-break order and keeping only strict
    # improvements makes the earliest (lowest-rank) candidate win ties.
    for motion in motion_order(search_range):
        x = block_x - motion  # candidate's left column in prev: x0 + d, d = -motion
        inside = (x >= 0) & (x + s <= width)
        if not inside.any():
            continue
        columns = np.clip(x[:, None] + pixel[None, :], 0, width - 1)  # (gw, s)
        candidate = prev_rows[:, columns].reshape(gh, s, gw, s)
        sad = np.abs(cur_blocks - candidate).sum(axis=(1, 3))
        better = inside[None, :] & (sad < best_cost)
        best_cost[better] = sad[better]
        best_motion[better] = motion
    return best_motion, best_cost.astype(np.int32)


#: ``runner_up`` of a block with no candidate more than one pixel away from its winner.
NO_RUNNER_UP = np.iinfo(np.int32).max


def runner_up(prev: np.ndarray, cur: np.ndarray, motion: np.ndarray, block_size: int, search_range: int):
    """The best SAD among a block's candidates more than one pixel from its winner (step 4b).

    Parameters
    ----------
    prev, cur : (H, W) uint8
        Previous and current processed grey frames.
    motion : (H // S, W // S) int32
        The winners, as :func:`block_match` returns them.
    block_size, search_range : int
        S and R, as for :func:`block_match`.

    Returns
    -------
    (H // S, W // S) int32
        Per block, the smallest SAD over the candidates inside ``prev`` whose
        motion ``m`` has ``|m - motion| > 1``; :data:`NO_RUNNER_UP` when there
        is none. Against the winner's SAD it tells a unique match from an
        ambiguous one (OpenCV StereoBM's ``uniquenessRatio`` test).
    """
    s = block_size
    height, width = cur.shape
    gh, gw = height // s, width // s
    cur_blocks = cur[: gh * s, : gw * s].astype(np.int32).reshape(gh, s, gw, s)
    prev_rows = prev[: gh * s].astype(np.int32)
    block_x = np.arange(gw) * s
    pixel = np.arange(s)
    best = np.full((gh, gw), NO_RUNNER_UP, dtype=np.int64)
    for m in range(-search_range, search_range + 1):
        x = block_x - m
        inside = (x >= 0) & (x + s <= width)
        if not inside.any():
            continue
        columns = np.clip(x[:, None] + pixel[None, :], 0, width - 1)
        sad = np.abs(cur_blocks - prev_rows[:, columns].reshape(gh, s, gw, s)).sum(axis=(1, 3))
        away = inside[None, :] & (np.abs(m - motion) > 1)
        best = np.where(away, np.minimum(best, sad), best)
    return best.astype(np.int32)


def texture(cur: np.ndarray, block_size: int) -> np.ndarray:
    """Horizontal gradient energy of each block (step 4c): the SAD of the block against itself shifted by one pixel.

    Parameters
    ----------
    cur : (H, W) uint8
        The current processed grey frame.
    block_size : int
        S.

    Returns
    -------
    (H // S, W // S) int32
        ``sum |cur[y, x + 1] - cur[y, x]|`` over the block's ``S`` rows and
        its ``S - 1`` pairs of horizontally adjacent pixels (0 when S = 1).
    """
    return _self_difference(cur, block_size, axis=3)


def vertical_texture(cur: np.ndarray, block_size: int) -> np.ndarray:
    """Vertical gradient energy of each block (step 4c): the SAD of the block against itself shifted by one row.

    Parameters
    ----------
    cur : (H, W) uint8
        The current processed grey frame.
    block_size : int
        S.

    Returns
    -------
    (H // S, W // S) int32
        ``sum |cur[y + 1, x] - cur[y, x]|`` over the block's ``S`` columns and
        its ``S - 1`` pairs of vertically adjacent pixels (0 when S = 1).
    """
    return _self_difference(cur, block_size, axis=1)


def _self_difference(cur: np.ndarray, block_size: int, *, axis: int) -> np.ndarray:
    """Per block, the sum of ``|difference|`` of neighbouring pixels within the block along ``axis``
    of the (block row, row in block, block column, column in block) view: 3 across, 1 down."""
    s = block_size
    height, width = cur.shape
    gh, gw = height // s, width // s
    blocks = cur[: gh * s, : gw * s].astype(np.int32).reshape(gh, s, gw, s)
    return np.abs(np.diff(blocks, axis=axis)).sum(axis=(1, 3)).astype(np.int32)


def magnitude_image(magnitude: np.ndarray, search_range: int) -> np.ndarray:
    """Step 5's grey image: ``|motion| * 255 // R`` as uint8 (all zeros when R = 0)."""
    if search_range == 0:
        return np.zeros(magnitude.shape, dtype=np.uint8)
    return (magnitude.astype(np.int32) * 255 // search_range).astype(np.uint8)


def histogram(magnitude: np.ndarray, search_range: int) -> np.ndarray:
    """Step 6: counts of each magnitude 0..R over all blocks, (R + 1,) int32."""
    return np.bincount(magnitude.ravel(), minlength=search_range + 1).astype(np.int32)


def peak_threshold(hist: np.ndarray) -> int:
    """Step 7: the bin of the histogram's global peak, the lowest bin winning ties."""
    return int(np.argmax(hist))


def column_extents(mask: np.ndarray):
    """Per block column: the first masked row, and one past the last.

    Returns ``(top, bottom)``, each (grid_width,) int32; a column with no
    masked block has ``top = grid_height`` and ``bottom = 0``.
    """
    gh = mask.shape[0]
    rows = np.arange(gh, dtype=np.int32)[:, None]
    top = np.where(mask, rows, gh).min(axis=0).astype(np.int32)
    bottom = np.where(mask, rows + 1, 0).max(axis=0).astype(np.int32)
    return top, bottom


def find_obstacles(projection, top, bottom, *, block_size: int, scale: int, min_column_blocks: int):
    """Step 9: maximal runs of block columns with ``projection >= min_column_blocks``.

    Each run gives an :class:`~bbme.Obstacle` whose box spans the run's
    columns and, vertically, its masked rows, in input-frame pixels (``x1``
    and ``y1`` exclusive). Listed largest area first, then left to right.
    """
    cell = block_size * scale
    # Plain lists: the grid is one row of Gw columns, and list slices are
    # cheaper than NumPy's per-element access on the per-frame host path.
    projection, top, bottom = (np.asarray(a).tolist() for a in (projection, top, bottom))
    obstacles = []
    c, n = 0, len(projection)
    while c < n:
        if projection[c] < min_column_blocks:
            c += 1
            continue
        start = c
        while c < n and projection[c] >= min_column_blocks:
            c += 1
        end = c  # exclusive
        obstacles.append(Obstacle(
            x0=start * cell, y0=min(top[start:end]) * cell,
            x1=end * cell, y1=max(bottom[start:end]) * cell,
            blocks=sum(projection[start:end]),
        ))
    obstacles.sort(key=lambda o: (-o.area, o.x0))
    return obstacles


def reduce(motion: np.ndarray, search_range: int) -> dict:
    """Steps 5 to 8 from a motion field: everything the kernels' reduction computes."""
    magnitude = np.abs(motion)
    hist = histogram(magnitude, search_range)
    threshold = peak_threshold(hist)
    mask = magnitude > threshold
    top, bottom = column_extents(mask)
    return {
        "motion_image": magnitude_image(magnitude, search_range),
        "histogram": hist,
        "threshold": threshold,
        "mask": mask,
        "projection": mask.sum(axis=0).astype(np.int32),
        "column_top": top,
        "column_bottom": bottom,
    }


def process_pair(prev_frame: np.ndarray, frame: np.ndarray, geometry: Geometry) -> dict:
    """Steps 1 to 8 (and 3b where the geometry asks for it) for two input frames; the reference bar step 9."""
    cur = preprocess(frame, geometry.scale)
    prev = registered_previous(preprocess(prev_frame, geometry.scale), cur, geometry.block_size,
                               geometry.vertical_range)
    motion, cost = block_match(prev, cur, geometry.block_size, geometry.search_range)
    out = reduce(motion, geometry.search_range)
    out.update(motion=motion, cost=cost)
    return out
