"""Obstacle boxes from moving blocks: connected regions of the block grid (``docs/ALGORITHM.md`` step 13)."""

from __future__ import annotations

import cv2
import numpy as np

from ..result import Obstacle

__all__ = ["moving_regions"]

_EIGHT_NEIGHBOURS = np.ones((3, 3), dtype=np.uint8)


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
    blocks = mask.astype(np.uint8)
    # OpenCV's dilation leaves the border alone (no block beyond the grid), as a binary dilation does.
    grown = cv2.dilate(blocks, _EIGHT_NEIGHBOURS, iterations=bridge, borderType=cv2.BORDER_CONSTANT,
                       borderValue=0) if bridge else blocks
    _, labels = cv2.connectedComponents(grown, connectivity=8, ltype=cv2.CV_32S)
    rows, cols = np.nonzero(mask)
    members = labels[rows, cols]
    counts = np.bincount(members)
    cell = block_size * scale
    obstacles = []
    for index in np.flatnonzero(counts >= min_blocks):
        if index == 0:
            continue  # the background label; moving blocks never carry it
        mine = members == index
        r, c = rows[mine], cols[mine]
        obstacles.append(Obstacle(
            x0=int(c.min()) * cell, y0=int(r.min()) * cell,
            x1=int(c.max() + 1) * cell, y1=int(r.max() + 1) * cell, blocks=int(counts[index]),
        ))
    obstacles.sort(key=lambda o: (-o.area, o.x0))
    return obstacles
