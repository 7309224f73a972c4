"""Moving blocks: confident blocks whose motion departs from the background's (``docs/ALGORITHM.md`` step 12)."""

from __future__ import annotations

import numpy as np

from .egomotion import BackgroundModel

__all__ = ["moving_blocks"]


def moving_blocks(motion: np.ndarray, confident: np.ndarray, model: BackgroundModel | None, *,
                  spreads: float, min_residual: float) -> np.ndarray:
    """Confident blocks moving differently from the background, faster or slower, either way.

    ``|motion - field| > max(spreads * spread, min_residual)``: more than
    ``spreads`` robust standard deviations of the background's own residuals,
    and more than ``min_residual`` pixels. A walker the camera follows (still
    in the image while the background moves) counts as much as one crossing
    against it. With no model, nothing is moving.

    Returns
    -------
    (grid_height, grid_width) bool
    """
    if model is None:
        return np.zeros(motion.shape, dtype=bool)
    limit = max(spreads * model.spread, min_residual)
    return confident & (np.abs(motion - model.field) > limit)
