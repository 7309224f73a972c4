"""Match confidence: which blocks' motion can be trusted (``docs/ALGORITHM.md`` step 10)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ..params import Geometry

__all__ = ["searchable_range", "textured_blocks", "confident_blocks"]


@lru_cache(maxsize=64)
def searchable_range(geometry: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """The motions each block column can be given: candidates inside the previous frame.

    Returns
    -------
    lowest, highest : (grid_width,) int64
        Block column ``bx`` (left edge ``x0 = bx * S``) searches motions
        ``lowest[bx] .. highest[bx]``: ``m <= x0`` keeps the candidate's left
        edge ``x0 - m`` inside the frame, ``m >= x0 + S - w`` its right edge.
        Read-only: one pair per geometry is kept.
    """
    g = geometry
    x0 = np.arange(g.grid_width, dtype=np.int64) * g.block_size
    highest = np.minimum(g.search_range, x0)
    lowest = -np.minimum(g.search_range, g.proc_width - g.block_size - x0)
    for limits in (lowest, highest):
        limits.setflags(write=False)
    return lowest, highest


def textured_blocks(texture: np.ndarray, *, geometry: Geometry, min_texture: int) -> np.ndarray:
    """(grid_height, grid_width) bool: blocks of at least ``min_texture`` grey levels per pixel pair,
    ``texture >= min_texture * S * (S - 1)`` (step 10's texture test)."""
    pairs = geometry.block_size * (geometry.block_size - 1)
    return texture.astype(np.int64) >= min_texture * pairs


def confident_blocks(motion: np.ndarray, cost: np.ndarray, second: np.ndarray, texture: np.ndarray,
                     vertical_texture: np.ndarray | None = None, *, geometry: Geometry, uniqueness: int,
                     distinctness: int, min_texture: int, vertical_distinctness: int = 0) -> np.ndarray:
    """Blocks whose match is trustworthy.

    A block is confident when all three hold:

    * **texture**: its horizontal gradient energy is at least ``min_texture``
      grey levels per pixel pair, ``texture >= min_texture * S * (S - 1)``;
    * **uniqueness**: no candidate more than a pixel from the winner comes
      within ``uniqueness`` percent of its cost,
      ``100 * second > (100 + uniqueness) * cost`` (StereoBM's test), nor
      within ``distinctness`` percent of the block's texture,
      ``100 * (second - cost) >= distinctness * texture``: the ratio alone
      says little where the winner's cost is near 0 (clean images,
      repeating patterns), while a candidate a period away on a repeating
      pattern is worse than the winner by far less than the block's own
      one-pixel self-difference; and, with ``vertical_distinctness``, nor
      within that percent of its vertical texture,
      ``100 * (second - cost) >= vertical_distinctness * vertical_texture``:
      a block whose rows slide vertically by a fraction of a pixel (what a
      registration in whole rows leaves, and what it cannot predict) changes
      its cost by about that fraction of its vertical texture at every
      candidate, so a winner by less than that is the slide's doing, not
      the motion's (a block of horizontal edges, a floor's joints);
    * **a minimum inside the range**: the winner is not at either end of the
      motions the block can search (:func:`searchable_range`), where the
      true minimum may lie beyond: the search range's ends, and at the frame's
      left and right edges, where part of the range is cut off.

    Parameters
    ----------
    motion, cost, second, texture : (grid_height, grid_width) int32
        The device's maps (steps 4, 4b, 4c).
    vertical_texture : (grid_height, grid_width) int32 or None
        Step 4c's vertical texture; needed when ``vertical_distinctness > 0``.
    geometry : Geometry
    uniqueness, distinctness, vertical_distinctness : int
        Percent, >= 0.
    min_texture : int
        Grey levels, >= 0.

    Returns
    -------
    (grid_height, grid_width) bool
    """
    g = geometry
    textured = textured_blocks(texture, geometry=g, min_texture=min_texture)
    best, runner_up = cost.astype(np.int64), second.astype(np.int64)
    unique = (100 * runner_up > (100 + uniqueness) * best) \
        & (100 * (runner_up - best) >= distinctness * texture.astype(np.int64))
    if vertical_distinctness:
        if vertical_texture is None:
            raise ValueError("vertical_distinctness > 0 needs vertical_texture, got None")
        unique &= 100 * (runner_up - best) >= vertical_distinctness * vertical_texture.astype(np.int64)
    lowest, highest = searchable_range(g)
    inside = (motion > lowest[None, :]) & (motion < highest[None, :])
    return textured & unique & inside
