"""Changed blocks: what the search cannot see move (``docs/ALGORITHM.md`` steps 12b and 12c).

A person walking straight at a camera that stands still hardly moves
sideways in the image: her box widens by under a pixel in 0.1 s until she is
close, and the search along rows gives her blocks the background's motion,
0. Her blocks do change, though (she grows, her legs and arms swing), and
the best match of a changed block costs more than a still block's, whose
cost is sensor noise and compression alone. While the camera stands still
that difference is the only evidence there is, and it needs no model of the
motion: the still background's blocks all cost about the same.

A moving camera hides a walker coming at it or walking away the same way:
her blocks move with the background at her place, which the fit of step 11
predicts. There
the background's own costs are not alike, since a block matched in whole
pixels misses its true sub-pixel match by up to half a pixel sideways and,
after the registration in whole rows, half a row up or down; what that
costs grows with the block's horizontal and vertical texture. Her blocks
change besides (she grows, her limbs swing), so their cost *per unit of
texture* is what stands out.
"""

from __future__ import annotations

import numpy as np

from ..params import Geometry
from .confidence import textured_blocks
from .egomotion import BackgroundModel
from .moving import judged_blocks
from .robust import median, robust_spread

__all__ = ["STILL_SHARE", "camera_still", "changed_blocks", "moving_changed_blocks"]

#: The camera stands still when more than this share of the textured blocks matched exactly in place:
#: the background is most of what the camera sees (the assumption of the robust fit of step 11).
STILL_SHARE = 0.5
#: A still background's winners lie within this many pixels of 0: its blocks matched where they were.
STILL_MATCH = 1
#: Fewer candidate blocks than this say nothing about the background's typical cost.
MIN_STILL_BLOCKS = 20
#: Smallest robust spread of the cost per unit of texture (step 12c): a few grey levels of the least
#: textured block's self-difference (``min_texture`` 2, 8 x 8 blocks: 1 / 224 per grey level).
MIN_CHANGE_SPREAD = 0.02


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


def moving_changed_blocks(motion: np.ndarray, cost: np.ndarray, texture: np.ndarray, vertical_texture: np.ndarray,
                          confident: np.ndarray, model: BackgroundModel | None, *, geometry: Geometry,
                          spreads: float, max_vertical: float | None) -> np.ndarray:
    """Blocks that changed on a moving camera, though the search found them moving with the background.

    The *candidates* are the confident blocks (step 10) that step 12 judges
    (:func:`~bbme.stages.moving.judged_blocks`) and whose winner lies within
    :data:`STILL_MATCH` pixel of the background's motion there. A candidate
    has *changed* when its score ``cost / (texture + vertical_texture)``
    exceeds the candidates' median score by more than ``spreads`` robust
    standard deviations (``1.4826 * MAD``, at least
    :data:`MIN_CHANGE_SPREAD`). The score divides the cost by what a
    misalignment of a pixel sideways and a row vertically would cost the
    block: the background's blocks miss their sub-pixel matches by up to
    half of each, a changed block by more than that explains.

    Confident blocks only, unlike step 12b's textured ones: on a moving
    camera a block that fails the confidence tests costs much for reasons of
    its own (a floor's near rows sliding vertically by more than the fit
    says, a block of horizontal edges), while a confident block's match is
    unique and inside its search range, so what it costs is its change. With
    no model, or fewer than :data:`MIN_STILL_BLOCKS` candidates, nothing has
    changed.

    Parameters
    ----------
    motion, cost, texture, vertical_texture : (grid_height, grid_width) int32
        The device's maps (steps 4 and 4c).
    confident : (grid_height, grid_width) bool
        Step 10's confident blocks.
    model : BackgroundModel or None
        Step 11's fit.
    geometry : Geometry
    spreads : float
        Robust standard deviations above the median score.
    max_vertical : float or None
        As for :func:`~bbme.stages.moving.moving_blocks`.

    Returns
    -------
    (grid_height, grid_width) bool
    """
    if model is None:
        return np.zeros(motion.shape, dtype=bool)
    candidates = (confident & judged_blocks(model, geometry=geometry, max_vertical=max_vertical)
                  & (np.abs(motion - model.field) <= STILL_MATCH))
    if np.count_nonzero(candidates) < MIN_STILL_BLOCKS:
        return np.zeros(motion.shape, dtype=bool)
    # Confident blocks are textured, so texture > 0 wherever S > 1; min_texture 0 lets flat ones through.
    score = cost / np.maximum(texture.astype(np.float64) + vertical_texture, 1.0)
    scores = score[candidates]
    typical = median(scores)
    spread = robust_spread(scores - typical, MIN_CHANGE_SPREAD)
    return candidates & (score > typical + spreads * spread)
