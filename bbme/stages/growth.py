"""A box's growth rate, robust to the jumps of block-sized boxes (``docs/ALGORITHM.md`` step 14).

A region's box changes width in whole blocks, and mostly not because the
object comes nearer: a young region fills in, a limb or a block of shadow
joins it, a flat shirt's blocks drop out for a frame. A least-squares or
Kalman rate follows each such jump for many frames; the median of the
pairwise slopes (Theil and Sen) ignores jumps that are a minority of the
window, and Sen's rank interval says whether the growth is there at all.
"""

from __future__ import annotations

import functools
import math

import numpy as np

__all__ = ["GROWTH_Z", "Growth", "theil_sen"]

#: One-sided 95 % normal quantile: a growth whose lower confidence bound is above
#: zero at this level is taken as real.
GROWTH_Z = 1.6448536269514722


class Growth:
    """Median slope and lower confidence bound of a series, from :func:`theil_sen`."""

    __slots__ = ("slope", "lower", "level")

    def __init__(self, slope: float, lower: float | None, level: float):
        self.slope = slope
        self.lower = lower
        self.level = level


def theil_sen(x: np.ndarray, y: np.ndarray, *, z: float = GROWTH_Z) -> Growth:
    """Theil-Sen slope of ``y`` against ``x``, with Sen's lower confidence bound.

    Parameters
    ----------
    x, y : (n,) float arrays
        Distinct, increasing ``x`` (frame numbers) and the values measured there.
    z : float
        Normal quantile of the bound (one-sided).

    Returns
    -------
    Growth
        ``slope``, the median of the ``n (n - 1) / 2`` pairwise slopes;
        ``lower``, the pairwise slope of rank ``(N - z sqrt(var S)) / 2``
        in ascending order (Sen 1968, ``var S = n (n - 1) (2n + 5) / 18``,
        Kendall's statistic without ties in ``x``), or ``None`` when ``n``
        is too small for any rank to reach that level; ``level``, the
        line's value at the last ``x``, through ``(median x, median y)``.

    ``scipy.stats.theilslopes`` computes the same slope and interval;
    written out here because it costs about 0.7 ms a call, more than a
    whole frame of the default preset, for the ten points a track holds.
    """
    n = len(x)
    if n < 2:
        return Growth(0.0, None, float(y[-1]) if n else 0.0)
    i, j = _pairs(n)
    slopes = np.sort((y[j] - y[i]) / (x[j] - x[i]))
    slope = _sorted_median(slopes)
    spread = z * math.sqrt(n * (n - 1) * (2 * n + 5) / 18)
    rank = int(round((len(slopes) - spread) / 2))
    lower = float(slopes[rank - 1]) if rank >= 1 else None
    intercept = _sorted_median(np.sort(y)) - slope * _sorted_median(x)
    return Growth(slope, lower, intercept + slope * float(x[-1]))


@functools.lru_cache(maxsize=None)
def _pairs(n: int):
    return np.triu_indices(n, 1)


def _sorted_median(values: np.ndarray) -> float:
    """Median of an ascending array (np.median costs more than the whole fit at these sizes)."""
    m = len(values) // 2
    return float(values[m]) if len(values) % 2 else (float(values[m - 1]) + float(values[m])) / 2
