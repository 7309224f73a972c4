"""A track's looming, robust to the jumps of block-sized boxes (``docs/ALGORITHM.md`` step 14).

An object that comes nearer at a constant speed ``V`` from distance ``Z``
has an image width ``w = f W / Z``, so ``1 / w = Z / (f W)`` falls on a
straight line in time and reaches 0 at contact: the time to contact is
where the line through ``1 / w`` crosses zero, ``-(1 / w) / (d(1 / w)/dt)``,
with no lag however fast the width grows near the end.

A region's box changes width in whole blocks, and often not because the
object comes nearer: a block gains or loses confidence, a limb joins. A
least-squares or Kalman line follows each such jump for many frames; the
median of the pairwise slopes (Theil and Sen) ignores jumps that are a
minority of the window, and Sen's rank interval says whether the slope is
there at all.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from .robust import median, sorted_median

__all__ = ["GROWTH_Z", "Line", "theil_sen"]

#: One-sided 95 % normal quantile of Sen's bounds: the time to contact acted on
#: is the latest that the growth allows at this level.
GROWTH_Z = 1.6448536269514722


class Line(NamedTuple):
    """Median slope, its confidence bounds and the line's last value, from :func:`theil_sen`."""

    slope: float
    lower: float | None
    upper: float | None
    level: float


def theil_sen(x: np.ndarray, y: np.ndarray, *, z: float = GROWTH_Z) -> Line:
    """Theil-Sen line of ``y`` against ``x``, with Sen's confidence bounds of its slope.

    Parameters
    ----------
    x, y : (n,) float arrays
        Distinct, increasing ``x`` (frame numbers) and the values measured there.
    z : float
        Normal quantile of each bound (one-sided).

    Returns
    -------
    Line
        ``slope``, the median of the ``N = n (n - 1) / 2`` pairwise slopes;
        ``lower`` and ``upper``, the pairwise slopes of ranks
        ``round((N -+ z sqrt(var S)) / 2)`` in ascending order (Sen 1968,
        ``var S = n (n - 1) (2n + 5) / 18``, Kendall's statistic without
        ties in ``x``), each ``None`` when ``n`` is too small for that rank
        to exist; ``level``, the line's value at the last ``x``, the line
        passing through ``(median x, median y)``.

    ``scipy.stats.theilslopes`` computes the same line and interval;
    written out here because it costs 30 times as much for the ten points
    a track holds (``bench/NOTES.md``), a third of a default-preset frame.
    """
    n = len(x)
    if n < 2:
        return Line(0.0, None, None, float(y[-1]) if n else 0.0)
    i, j = _pairs(n)
    slopes = np.sort((y[j] - y[i]) / (x[j] - x[i]))
    slope = sorted_median(slopes)
    spread = z * math.sqrt(n * (n - 1) * (2 * n + 5) / 18)
    low_rank, high_rank = int(round((len(slopes) - spread) / 2)), int(round((len(slopes) + spread) / 2))
    lower = float(slopes[low_rank - 1]) if low_rank >= 1 else None
    upper = float(slopes[high_rank]) if high_rank < len(slopes) else None
    intercept = median(y) - slope * sorted_median(x)
    return Line(slope, lower, upper, intercept + slope * float(x[-1]))


@functools.lru_cache(maxsize=None)
def _pairs(n: int):
    return np.triu_indices(n, 1)
