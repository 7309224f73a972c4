"""Changed blocks: what a still camera's search cannot see move (``docs/ALGORITHM.md`` step 12b).

A person walking straight at a camera that stands still hardly moves
sideways in the image: her box widens by under a pixel in 0.1 s until she is
close, and the search along rows gives her blocks the background's motion,
0. Her blocks do change, though (she grows, her legs and arms swing), and
the best match of a changed block costs more than a still block's, whose
cost is sensor noise and compression alone. While the camera stands still
that difference is the only evidence there is, and it needs no model of the
motion: the still background's blocks all cost about the same.
"""

from __future__ import annotations

import numpy as np

from ..params import Geometry
from .confidence import textured_blocks
from .robust import median, robust_spread

__all__ = ["STILL_SHARE", "camera_still", "changed_blocks"]

#: The camera stands still when more than this share of the textured blocks matched exactly in place:
#: the background is most of what the camera sees (the assumption of the robust fit of step 11).
STILL_SHARE = 0.5
#: A still background's winners lie within this many pixels of 0: its blocks matched where they were.
STILL_MATCH = 1
#: Fewer candidate blocks than this say nothing about the still background's typical cost.
MIN_STILL_BLOCKS = 20


def camera_still(motion: np.ndarray, texture: np.ndarray, *, geometry: Geometry, min_texture: int) -> bool:
    """Whether the camera stood still between the two frames compared.

    It did when more than :data:`STILL_SHARE` of the textured blocks
    (``texture >= min_texture * S * (S - 1)``, confident or not) matched
    exactly in place, motion 0: the background is most of what the camera
    sees, and a still background matches where it was. Confident or not: a
    shaking camera leaves many textured blocks with no good match anywhere,
    and their winners scatter; counting only the confident blocks would take
    it for still between its jolts.
    """
    textured = textured_blocks(texture, geometry=geometry, min_texture=min_texture)
    return bool(np.count_nonzero(textured & (motion == 0)) > STILL_SHARE * np.count_nonzero(textured))


def changed_blocks(motion: np.ndarray, cost: np.ndarray, texture: np.ndarray, *, geometry: Geometry,
                   spreads: float, min_texture: int, still: bool | None = None) -> np.ndarray:
    """Blocks that changed while the camera stood still, though the search found them in place.

    Nothing has changed unless the camera stood still (:func:`camera_still`).
    Then the *candidates* are the textured blocks whose winner lies within
    :data:`STILL_MATCH` pixel of 0 (confident or not again: a changing block
    often fails the uniqueness tests), and a candidate has *changed* when
    both hold:

    * its cost exceeds the candidates' median cost by more than ``spreads``
      robust standard deviations (``1.4826 * MAD`` of the candidates' costs,
      at least one grey level): the still background's cost is noise and
      compression, about the same at every block;
    * its cost stays below its texture, the block's own one-pixel
      self-difference: a block whose change outweighs its horizontal
      structure is one whose rows slid vertically (a ceiling lamp's edges
      while the robot creeps forward, most of the image still matching in
      place), not one the row search compares fairly.

    Parameters
    ----------
    motion, cost, texture : (grid_height, grid_width) int32
        The device's maps (steps 4 and 4c).
    geometry : Geometry
    spreads : float
        Robust standard deviations above the median cost.
    min_texture : int
        Grey levels per pixel pair (step 10's texture test).
    still : bool or None
        :func:`camera_still` of these maps where the caller has it already;
        ``None``: decided here.

    Returns
    -------
    (grid_height, grid_width) bool
    """
    if still is None:
        still = camera_still(motion, texture, geometry=geometry, min_texture=min_texture)
    if not still:
        return np.zeros(motion.shape, dtype=bool)
    textured = textured_blocks(texture, geometry=geometry, min_texture=min_texture)
    candidates = textured & (np.abs(motion) <= STILL_MATCH)
    costs = cost[candidates].astype(np.float64)
    if costs.size < MIN_STILL_BLOCKS:
        return np.zeros(motion.shape, dtype=bool)
    typical = median(costs)
    spread = robust_spread(costs - typical, 1.0)
    return candidates & (cost > typical + spreads * spread) & (cost < texture)
