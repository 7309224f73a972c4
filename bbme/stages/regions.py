"""Obstacle boxes from moving blocks: connected regions of the block grid (``docs/ALGORITHM.md`` step 13)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from ..result import Obstacle

__all__ = ["moving_regions"]

_EIGHT_NEIGHBOURS = np.ones((3, 3), dtype=bool)


def moving_regions(mask: np.ndarray, *, block_size: int, scale: int, min_blocks: int,
                   bridge: int = 1) -> list[Obstacle]:
    """Obstacles: groups of moving blocks that lie together.

    Moving blocks at most ``2 * bridge`` blocks apart (in any of the eight
    directions) belong to one region: a walker's blocks are rarely all
    confident, so its moving blocks come with gaps. A region of at least
    ``min_blocks`` moving blocks is an obstacle; its box spans its moving
    blocks, in input-frame pixels (``x1``, ``y1`` exclusive), and ``blocks``
    counts them. Largest area first, then left to right, as in step 9.

    Parameters
    ----------
    mask : (grid_height, grid_width) bool
    block_size, scale : int
    min_blocks : int
    bridge : int
        Blocks a gap may span on each side (0: only touching blocks join).

    Returns
    -------
    list of Obstacle
    """
    if not mask.any():
        return []
    grown = ndimage.binary_dilation(mask, _EIGHT_NEIGHBOURS, iterations=bridge) if bridge else mask
    labels, _ = ndimage.label(grown, _EIGHT_NEIGHBOURS)
    cell = block_size * scale
    obstacles = []
    for index, window in enumerate(ndimage.find_objects(labels), start=1):
        members = (labels[window] == index) & mask[window]
        count = int(members.sum())
        if count < min_blocks:
            continue
        rows, cols = np.nonzero(members)
        y0, x0 = window[0].start, window[1].start
        obstacles.append(Obstacle(
            x0=int(x0 + cols.min()) * cell, y0=int(y0 + rows.min()) * cell,
            x1=int(x0 + cols.max() + 1) * cell, y1=int(y0 + rows.max() + 1) * cell, blocks=count,
        ))
    obstacles.sort(key=lambda o: (-o.area, o.x0))
    return obstacles
