"""Moving blocks: confident blocks whose motion departs from the background's (``docs/ALGORITHM.md`` step 12)."""

from __future__ import annotations

import numpy as np

from ..params import Geometry
from .confidence import searchable_range
from .egomotion import BackgroundModel

__all__ = ["judged_blocks", "moving_blocks"]


def judged_blocks(model: BackgroundModel, *, geometry: Geometry, max_vertical: float | None) -> np.ndarray:
    """(grid_height, grid_width) bool: the blocks whose search could have matched the background.

    The model's motion lies strictly inside the motions the block can search
    (:func:`~bbme.stages.confidence.searchable_range`), and with
    ``max_vertical`` the fitted camera motion moves the block vertically by
    at most that many pixels (see :func:`moving_blocks`).
    """
    lowest, highest = searchable_range(geometry)
    judged = (model.field > lowest[None, :]) & (model.field < highest[None, :])
    if max_vertical is not None:
        judged &= np.abs(model.vertical_field()) <= max_vertical
    return judged


def moving_blocks(motion: np.ndarray, confident: np.ndarray, model: BackgroundModel | None, *,
                  geometry: Geometry, spreads: float, min_residual: float,
                  max_vertical: float | None = None) -> np.ndarray:
    """Confident blocks moving differently from the background, faster or slower, either way.

    ``|motion - field| > max(spreads * spread, min_residual)``: more than
    ``spreads`` robust standard deviations of the background's own residuals,
    and more than ``min_residual`` pixels. A walker the camera follows (still
    in the image while the background moves) counts as much as one crossing
    against it. With no model, nothing is moving.

    Only blocks that could have matched the background are judged: the
    model's motion must lie strictly inside the motions the block can search
    (:func:`~bbme.stages.confidence.searchable_range`). In the columns at the
    frame's edges the frame cuts the range; where it cuts off the
    background's own motion (the edge towards which a pan moves the image),
    the block's winner is whichever candidate happens to fit best, and its
    departure from the background says nothing. With ``max_vertical``, only
    blocks that the fitted camera motion moves vertically by at most that
    many pixels (:meth:`~bbme.stages.egomotion.BackgroundModel.vertical_field`)
    are judged: the search compares a block with the same rows of the
    previous frame, so where the background slides up or down by more than
    the half pixel the search rounds to anyway, no candidate is the block's
    true match, and an oblique edge slid vertically looks like one slid
    sideways.

    Parameters
    ----------
    motion : (grid_height, grid_width) int32
    confident : (grid_height, grid_width) bool
    model : BackgroundModel or None
    geometry : Geometry
    spreads, min_residual : float
    max_vertical : float or None
        Pixels of vertical background motion beyond which a block is not
        judged; ``None``: every block is.

    Returns
    -------
    (grid_height, grid_width) bool
    """
    if model is None:
        return np.zeros(motion.shape, dtype=bool)
    limit = max(spreads * model.spread, min_residual)
    judged = judged_blocks(model, geometry=geometry, max_vertical=max_vertical)
    return confident & judged & (np.abs(motion - model.field) > limit)
