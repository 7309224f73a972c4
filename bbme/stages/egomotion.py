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
With ``balance``, each occupied cell of an ``n`` x ``n`` partition of the
image counts the same in all three, so that "a minority" means a minority
of the image, not of its texture.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .robust import median, robust_spread, weighted_median_of_integers, weighted_spread

__all__ = ["TERMS", "BackgroundModel", "fit_background"]

#: The model's terms in order; a fit uses the first 1, 3 or 5 of them (:data:`ORDERS`).
TERMS = ("1", "x", "y", "x^2", "x*y")
ORDERS = (1, 3, 5)
#: Tukey's biweight tuning constant: 95 % efficiency on Gaussian residuals.
TUKEY_C = 4.685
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
        p = (*self.coefficients, 0.0, 0.0, 0.0, 0.0)
        aspect = grid_height / grid_width
        vertical = np.dot((aspect * p[1], aspect * p[3], aspect * p[4]), _vertical_terms(grid_height, grid_width))
        return vertical.reshape(grid_height, grid_width)

    def as_dict(self) -> dict:
        return {"terms": list(TERMS[:len(self.coefficients)]),
                "coefficients": [round(c, 4) for c in self.coefficients],
                "spread": round(self.spread, 4), "blocks": self.blocks, "inliers": self.inliers}


@lru_cache(maxsize=64)
def _terms_by_block(grid_height: int, grid_width: int) -> np.ndarray:
    """(5, grid_height * grid_width): each term's values at the block centres, one row per term.

    One row per term, not one per block: gathering the confident blocks and
    weighting them are then contiguous operations.
    """
    rows, cols = np.mgrid[0:grid_height, 0:grid_width]
    x = ((cols + 0.5) / grid_width * 2 - 1).ravel()
    y = ((rows + 0.5) / grid_height * 2 - 1).ravel()
    terms = np.stack([np.ones_like(x), x, y, x * x, x * y])
    terms.setflags(write=False)
    return terms


@dataclass(frozen=True)
class _Design:
    """What a fit of ``terms`` terms on one block grid needs besides the motions, computed once."""

    terms: np.ndarray  # (terms, blocks): each term at each block centre
    table: np.ndarray  # (blocks, pairs + terms): per block, each unordered pair of terms multiplied, then each term
    pairs: int  # how many of ``table``'s columns are pairs
    where: np.ndarray  # (terms, terms): the column of ``table`` that gives the normal matrix's entry
    ridge: np.ndarray  # (terms, terms)


@lru_cache(maxsize=64)
def _vertical_terms(grid_height: int, grid_width: int) -> np.ndarray:
    """(3, grid_height * grid_width): ``y``, ``x y`` and ``y^2`` at the block centres, the terms of ``v``."""
    _, x, y = _terms_by_block(grid_height, grid_width)[:3]
    terms = np.stack([y, x * y, y * y])
    terms.setflags(write=False)
    return terms


@lru_cache(maxsize=64)
def _design(grid_height: int, grid_width: int, terms: int) -> _Design:
    # The normal equations of each iteration are weighted sums of per-block products that do
    # not change (the terms' pairwise products for the matrix, the terms for the right-hand
    # side, weighted by weight times motion): one small matrix product per iteration gives them
    # all. Block-major, so that gathering the confident blocks copies whole rows.
    rows = _terms_by_block(grid_height, grid_width)[:terms]
    first, second = np.triu_indices(terms)
    where = np.empty((terms, terms), dtype=np.intp)
    where[first, second] = where[second, first] = np.arange(first.size)
    table = np.ascontiguousarray(np.vstack([rows[first] * rows[second], rows]).T)
    design = _Design(rows, table, int(first.size), where, 1e-9 * np.eye(terms))
    for array in (design.table, design.where, design.ridge):
        array.setflags(write=False)
    return design


@lru_cache(maxsize=64)
def _cell_of_block(grid_height: int, grid_width: int, cells: int) -> np.ndarray:
    """(grid_height * grid_width,) intp: each block's cell of the ``cells`` x ``cells`` partition, row-major."""
    rows, cols = np.mgrid[0:grid_height, 0:grid_width]
    cell = ((rows * cells // grid_height) * cells + cols * cells // grid_width).ravel()
    cell.setflags(write=False)
    return cell


def balance_weights(shape: tuple[int, int], used: np.ndarray, cells: int) -> np.ndarray:
    """Per used block (flat indices ``used``), ``1 / n``: ``n`` the used blocks in its cell of a ``cells`` x
    ``cells`` partition of the grid, so that every occupied cell weighs the same; scaled to a mean of 1."""
    cell = _cell_of_block(*shape, cells).take(used)
    weights = 1.0 / np.bincount(cell).take(cell)
    return weights * (used.size / weights.sum())


def fit_background(motion: np.ndarray, confident: np.ndarray, *, min_blocks: int, spread_floor: float,
                   max_terms: int = 5, balance: int = 0) -> BackgroundModel | None:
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
    balance : int
        0: every confident block counts the same. ``n`` > 0: the grid is cut
        into ``n`` x ``n`` cells and each occupied cell counts the same
        (:func:`balance_weights`) in the start, the weights and the spread, so
        that a textured object holding many confident blocks in a small part
        of the image does not outvote a background spread thinly over the rest.

    Returns
    -------
    BackgroundModel or None
    """
    used = np.flatnonzero(confident.ravel())
    count = int(used.size)
    if count < max(min_blocks, 1):
        return None
    terms = max(t for t in ORDERS if t <= max_terms and (t == 1 or count >= BLOCKS_PER_TERM * t))
    design = _design(*motion.shape, terms)
    pairs = design.pairs
    products = design.table.take(used, axis=0)  # (count, pairs + terms)
    a = products[:, pairs:]  # (count, terms): the design matrix
    motions = motion.ravel().take(used)
    u = motions.astype(np.float64)
    # Row 0: the weights, for the normal matrix; row 1: the weights times the motions, for the right-hand side.
    weighted = np.empty((2, count))
    prior = balance_weights(motion.shape, used, balance) if balance else None

    def spread_of(residuals):
        return robust_spread(residuals, spread_floor) if prior is None else weighted_spread(residuals, prior, spread_floor)

    p = np.zeros(terms)
    p[0] = median(u) if prior is None else weighted_median_of_integers(motions, prior)
    for _ in range(ITERATIONS):
        residuals = u - a @ p
        z = residuals / (TUKEY_C * spread_of(residuals))
        weights = weighted[0]
        np.maximum(1 - z * z, 0.0, out=weights)  # Tukey's biweight: (1 - z^2)^2 inside |z| < 1, 0 beyond
        weights *= weights
        if prior is not None:
            weights *= prior
        if np.count_nonzero(weights) < terms:
            break
        np.multiply(weights, u, out=weighted[1])
        sums = weighted @ products
        # LAPACK's gesv, as np.linalg.solve calls it, without the wrapper's checks (a fifth of the fit's time).
        _, _, updated, info = _gesv()(sums[0, :pairs][design.where] + design.ridge, sums[1, pairs:])
        if info:
            break
        converged = max(map(abs, (updated - p).tolist())) < TOLERANCE
        p = updated
        if converged:
            break
    residuals = u - a @ p
    spread = spread_of(residuals)
    inliers = int(np.count_nonzero(np.abs(residuals) < TUKEY_C * spread))
    field = (p @ design.terms).reshape(motion.shape)
    return BackgroundModel(tuple(p.tolist()), spread, count, inliers, field)


@lru_cache(maxsize=1)
def _gesv():
    # Imported on first use, not with bbme: scipy.linalg adds 40 ms to ``import bbme``.
    from scipy.linalg.lapack import dgesv
    return dgesv
