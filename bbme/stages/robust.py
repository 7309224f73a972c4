"""Robust statistics the host stages share: the median, and the spread from the median absolute deviation."""

from __future__ import annotations

import numpy as np

__all__ = ["MAD_TO_SIGMA", "median", "sorted_median", "robust_spread"]

#: MAD to standard deviation for Gaussian residuals.
MAD_TO_SIGMA = 1.4826


def sorted_median(values: np.ndarray) -> float:
    """The median of a non-empty ascending 1-D array (``np.median`` costs more than a small fit)."""
    half = len(values) // 2
    if len(values) % 2:
        return float(values[half])
    return (float(values[half - 1]) + float(values[half])) / 2


def median(values: np.ndarray) -> float:
    """The median of a non-empty 1-D array, as ``np.median`` gives it.

    A sort, not a partition: motions and costs are integers, and a selection
    over values with many ties costs several times a (vectorised) sort of them.
    """
    return sorted_median(np.sort(values))


def robust_spread(deviations: np.ndarray, floor: float) -> float:
    """``1.4826 * median |deviations|``, a standard deviation that outliers do not move; at least ``floor``."""
    return max(MAD_TO_SIGMA * median(np.abs(deviations)), floor)
