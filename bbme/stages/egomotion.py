"""Ego-motion: the background's horizontal motion field, fitted robustly (``docs/ALGORITHM.md`` step 11).

A camera on a robot sees the background move by ``u(x, y)``: about the same
everywhere when it pans (yaw), growing with ``x`` when it drives forward
(expansion from the focus of expansion), and with ``x * y`` over a ground plane
seen from above the floor. The pseudo-perspective model

    u = p0 + p1 x + p2 y + p3 x^2 + p4 x y        (x, y block centres scaled to -1..1)

covers pan, yaw and forward motion over a floor; it is fitted to the confident
blocks by iteratively reweighted least squares with Tukey's biweight, started
from the median, so that moving objects (a minority of the confident blocks)
do not pull it. The spread of the inliers' residuals, by the median absolute
deviation, says how far a block must depart from the model to be moving.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

__all__ = ["TERMS", "BackgroundModel", "fit_background"]

#: The model's terms in order; a fit uses the first 1, 3 or 5 of them (:data:`ORDERS`).
TERMS = ("1", "x", "y", "x^2", "x*y")
ORDERS = (1, 3, 5)
#: Tukey's biweight tuning constant: 95 % efficiency on Gaussian residuals.
TUKEY_C = 4.685
#: MAD to standard deviation for Gaussian residuals.
MAD_TO_SIGMA = 1.4826
#: A fit of n terms needs this many confident blocks per term, else fewer terms are fitted.
BLOCKS_PER_TERM = 10
ITERATIONS = 10
#: Coefficients (pixels) that move less than this between iterations have converged: far below
#: the half pixel by which integer motions are off anyway.
TOLERANCE = 1e-2


@dataclass(frozen=True)
class BackgroundModel:
    """A fitted background motion field.

    Attributes
    ----------
    coefficients : tuple of float
        ``p0, p1, ...`` for the first ``len(coefficients)`` of :data:`TERMS`, in processed pixels per frame.
    spread : float
        Robust standard deviation of the confident blocks' residuals (at least the floor asked for).
    blocks : int
        Confident blocks the fit used.
    inliers : int
        Confident blocks within the biweight's reach of the model.
    field : (grid_height, grid_width) float64
        The model evaluated at every block centre.
    """

    coefficients: tuple[float, ...]
    spread: float
    blocks: int
    inliers: int
    field: np.ndarray

    def vertical_field(self) -> np.ndarray:
        """(grid_height, grid_width) float64: the vertical motion of the camera motion the fit describes.

        The terms that come from a camera's rotation and forward motion also
        move the image vertically, by a known amount: a yaw moves the corners
        (``p3 x^2`` goes with ``p3 (Gh / Gw) x y``), expansion moves the top
        and bottom rows (``p1 x`` with ``p1 (Gh / Gw) y``), a floor seen from
        above its near rows (``p4 x y`` with ``p4 (Gh / Gw) y^2``):
        ``v = (Gh / Gw) y (p1 + p3 x + p4 y)`` in processed pixels, the
        terms that were not fitted taken as 0. (``p0`` and ``p2`` imply no
        vertical motion.)
        """
        grid_height, grid_width = self.field.shape
        design = _design(grid_height, grid_width)
        p = (*self.coefficients, 0.0, 0.0, 0.0, 0.0)
        x, y = design[:, 1], design[:, 2]
        vertical = (grid_height / grid_width) * y * (p[1] + p[3] * x + p[4] * y)
        return vertical.reshape(grid_height, grid_width)

    def as_dict(self) -> dict:
        return {"terms": list(TERMS[:len(self.coefficients)]),
                "coefficients": [round(c, 4) for c in self.coefficients],
                "spread": round(self.spread, 4), "blocks": self.blocks, "inliers": self.inliers}


@lru_cache(maxsize=64)
def _design(grid_height: int, grid_width: int) -> np.ndarray:
    """(grid_height * grid_width, 5) values of the terms at the block centres."""
    rows, cols = np.mgrid[0:grid_height, 0:grid_width]
    x = ((cols + 0.5) / grid_width * 2 - 1).ravel()
    y = ((rows + 0.5) / grid_height * 2 - 1).ravel()
    design = np.stack([np.ones_like(x), x, y, x * x, x * y], axis=1)
    design.setflags(write=False)
    return design


def _median(values: np.ndarray) -> float:
    """The median of a non-empty 1-D array (``np.median`` without its generality, which costs more here)."""
    n = values.size
    half = n // 2
    if n % 2:
        return float(np.partition(values, half)[half])
    low, high = np.partition(values, (half - 1, half))[half - 1:half + 1]
    return float(low + high) / 2


def _spread(residuals: np.ndarray, floor: float) -> float:
    return max(MAD_TO_SIGMA * _median(np.abs(residuals)), floor)


def fit_background(motion: np.ndarray, confident: np.ndarray, *, min_blocks: int, spread_floor: float,
                   max_terms: int = 5) -> BackgroundModel | None:
    """Fit the background's motion field to the confident blocks.

    Parameters
    ----------
    motion : (grid_height, grid_width) int32
    confident : (grid_height, grid_width) bool
    min_blocks : int
        Fewer confident blocks than this: no model (``None``): nothing can be
        said about what moves.
    spread_floor : float
        Lower bound of the residuals' spread, in pixels: integer motions
        are off the true, continuous field by up to half a pixel.
    max_terms : int
        1 (a pan), 3 (plus linear terms) or 5 (pseudo-perspective, default).
        Fewer are fitted when there are fewer than :data:`BLOCKS_PER_TERM`
        confident blocks per term.

    Returns
    -------
    BackgroundModel or None
    """
    from scipy.linalg.lapack import dgesv  # here, not at import: scipy.linalg adds 40 ms to ``import bbme``

    design = _design(*motion.shape)
    used = confident.ravel()
    count = int(np.count_nonzero(used))
    if count < max(min_blocks, 1):
        return None
    terms = max(t for t in ORDERS if t <= max_terms and (t == 1 or count >= BLOCKS_PER_TERM * t))
    a, u = design[used, :terms], motion.ravel()[used].astype(np.float64)
    a_t = a.T
    p = np.zeros(terms)
    p[0] = _median(u)
    ridge = 1e-9 * np.eye(terms)
    for _ in range(ITERATIONS):
        residuals = u - a @ p
        z = residuals / (TUKEY_C * _spread(residuals, spread_floor))
        weights = np.maximum(1 - z * z, 0.0)  # Tukey's biweight: (1 - z^2)^2 inside |z| < 1, 0 beyond
        weights *= weights
        if np.count_nonzero(weights) < terms:
            break
        weighted = a_t * weights
        # LAPACK's gesv, as np.linalg.solve calls it, without the wrapper's checks (a fifth of the fit's time).
        _, _, updated, info = dgesv(weighted @ a + ridge, weighted @ u)
        if info:
            break
        converged = max(map(abs, (updated - p).tolist())) < TOLERANCE
        p = updated
        if converged:
            break
    residuals = u - a @ p
    spread = _spread(residuals, spread_floor)
    inliers = int(np.count_nonzero(np.abs(residuals) < TUKEY_C * spread))
    field = (design[:, :terms] @ p).reshape(motion.shape)
    return BackgroundModel(tuple(p.tolist()), spread, count, inliers, field)
