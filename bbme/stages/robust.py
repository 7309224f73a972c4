"""Robust statistics the host stages share: the median, and the spread from the median absolute deviation."""

from __future__ import annotations

import numpy as np

__all__ = ["MAD_TO_SIGMA", "median", "sorted_median", "robust_spread", "weighted_median", "weighted_median_of_integers",
           "weighted_spread"]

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


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The lower weighted median: the smallest value whose weights, with the smaller values', reach half.

    ``weights`` are positive; equal weights give the lower of the two middle
    values of an even count (not their mean, as :func:`median`). Equal values
    may come in any order: the value where the running sum reaches half does
    not depend on it.
    """
    order = values.argsort()
    cumulative = weights.take(order).cumsum()  # methods and take: a fifth less than the functions and indexing
    return float(values[order[cumulative.searchsorted(cumulative[-1] / 2)]])


def weighted_median_of_integers(values: np.ndarray, weights: np.ndarray) -> int:
    """:func:`weighted_median` of integer ``values``, by a weighted count of each value (no sort)."""
    low = int(values.min())
    cumulative = np.cumsum(np.bincount(values - low, weights=weights))
    return low + int(np.searchsorted(cumulative, cumulative[-1] / 2))


def weighted_spread(deviations: np.ndarray, weights: np.ndarray, floor: float) -> float:
    """:func:`robust_spread` with each deviation counted by its weight (the weighted median of ``|deviations|``)."""
    return max(MAD_TO_SIGMA * weighted_median(np.abs(deviations), weights), floor)
