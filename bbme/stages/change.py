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
from .egomotion import MAD_TO_SIGMA, BackgroundModel, _median

__all__ = ["STILL_FIELD", "changed_blocks"]

#: A background whose fitted motion stays under half a pixel everywhere is one the integer search
#: cannot tell from a still camera: half a pixel is the rounding it allows (``spread_floor``).
STILL_FIELD = 0.5
#: A still background's winners lie within this many pixels of its field: its blocks matched where they were.
STILL_MATCH = 1.0
#: Fewer candidate blocks than this say nothing about the still background's typical cost.
MIN_STILL_BLOCKS = 20


def changed_blocks(motion: np.ndarray, cost: np.ndarray, texture: np.ndarray, model: BackgroundModel | None, *,
                   geometry: Geometry, spreads: float, min_texture: int) -> np.ndarray:
    """Blocks that changed while the camera stood still, though the search found them in place.

    Only while the camera is still: the fitted field under
    :data:`STILL_FIELD` pixels at every block. The candidates are the
    textured blocks (``texture >= min_texture * S * (S - 1)``, confident or
    not: a changing block often fails the uniqueness tests) whose winner lies
    within :data:`STILL_MATCH` pixel of the field. A candidate has *changed*
    when both hold:

    * its cost exceeds the candidates' median cost by more than ``spreads``
      robust standard deviations (``1.4826 * MAD`` of the candidates' costs,
      at least one grey level): the still background's cost is noise and
      compression, about the same at every block;
    * its cost stays below its texture, the block's own one-pixel
      self-difference: a block whose change outweighs its horizontal
      structure is one whose rows slid vertically (a ceiling lamp's edges
      while the robot creeps forward, which the field cannot tell from a
      standstill), not one the row search compares fairly.

    Parameters
    ----------
    motion, cost, texture : (grid_height, grid_width) int32
        The device's maps (steps 4 and 4c).
    model : BackgroundModel or None
        Step 11's fit; ``None``: nothing has changed.
    geometry : Geometry
    spreads : float
        Robust standard deviations above the median cost.
    min_texture : int
        Grey levels per pixel pair (step 10's texture test).

    Returns
    -------
    (grid_height, grid_width) bool
    """
    if model is None or float(np.abs(model.field).max()) >= STILL_FIELD:
        return np.zeros(motion.shape, dtype=bool)
    g = geometry
    candidates = texture >= min_texture * g.block_size * (g.block_size - 1)
    candidates &= np.abs(motion - model.field) <= STILL_MATCH
    costs = cost[candidates].astype(np.float64)
    if costs.size < MIN_STILL_BLOCKS:
        return np.zeros(motion.shape, dtype=bool)
    typical = _median(costs)
    spread = max(MAD_TO_SIGMA * _median(np.abs(costs - typical)), 1.0)
    return candidates & (cost > typical + spreads * spread) & (cost < texture)
