"""Where a missed walker is lost: the first stage of the pipeline that did not carry it on.

Every true box of every frame gets one *fate* (``docs/EVALUATION.md``,
"Where the missed walkers go"), decided from what the detector returned for
that frame, in the order the stages run, the first that holds:

``reported``
    a reported obstacle matches the box (the one-to-one match the recall counts);
``unconfirmed``
    one of the frame's own detections matches it (horizontal IoU at least
    ``min_iou``), but tracking has not reported it (not confirmed yet, or
    matched to another box);
``misplaced``
    a detection or a reported obstacle overlaps it sideways, but by less
    than ``min_iou``;
``few moving``
    some of the blocks under the box are moving (masked), but they made no
    obstacle that overlaps it: too few for a region (or, for the paper's
    rule, for a column);
``background``
    blocks under the box are confident but none is moving: its motion
    matches the background's (a walker moving towards or away from the
    camera, or too slowly across);
``no confident``
    none of the blocks under the box is confident (presets without match
    confidence: none is moving; such presets never give ``background``).

A block is under a box when the block's cell (``block_size * scale`` input
pixels square) overlaps it.
"""

from __future__ import annotations

from typing import Sequence as SequenceOf

import numpy as np

from .metrics import horizontal_iou

__all__ = ["FATES", "LOSSES", "fates"]

#: Every fate, in the order the stages run (``reported`` first).
FATES = ("reported", "unconfirmed", "misplaced", "few moving", "background", "no confident")
#: The fates of a missed box.
LOSSES = FATES[1:]


def _blocks_under(box, shape: tuple[int, int], cell: int) -> tuple[slice, slice]:
    rows, cols = shape
    r0, r1 = max(0, box.y0 // cell), min(rows, -(-box.y1 // cell))
    c0, c1 = max(0, box.x0 // cell), min(cols, -(-box.x1 // cell))
    return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))


def fates(truth: SequenceOf, matched: set[int], *, detections: SequenceOf, obstacles: SequenceOf,
          mask: np.ndarray, valid: np.ndarray | None, cell: int, min_iou: float) -> tuple[str, ...]:
    """The fate of each true box of one frame.

    Parameters
    ----------
    truth : sequence of boxes
        The frame's true boxes (anything with ``x0, y0, x1, y1`` in input pixels).
    matched : set of int
        Indices into ``truth`` of the boxes a reported obstacle matches
        (:func:`~bbme.evaluation.metrics.match_frame`).
    detections, obstacles : sequence of boxes
        The frame's own detections and the reported obstacles (``Result.detections``, ``Result.obstacles``).
    mask : (grid_height, grid_width) bool
        Moving blocks (``Result.mask``).
    valid : (grid_height, grid_width) bool or None
        Confident blocks (``Result.valid``); ``None`` for presets without match confidence.
    cell : int
        Input pixels per block side (``block_size * scale``), >= 1.
    min_iou : float

    Returns
    -------
    tuple of str
        One of :data:`FATES` per true box, in ``truth``'s order.
    """
    if isinstance(cell, bool) or not isinstance(cell, int) or cell < 1:
        raise ValueError(f"cell must be an int >= 1, got {cell!r}")
    mask = np.asarray(mask)
    if mask.ndim != 2 or mask.dtype != bool:
        raise ValueError(f"mask must be a 2-D bool array, got {mask.dtype} of shape {mask.shape}")
    if valid is not None and np.shape(valid) != mask.shape:
        raise ValueError(f"valid must have the mask's shape {mask.shape}, got {np.shape(valid)}")
    out = []
    for index, box in enumerate(truth):
        if index in matched:
            out.append("reported")
        elif any(horizontal_iou(box, d) >= min_iou - 1e-12 for d in detections):
            out.append("unconfirmed")
        elif any(horizontal_iou(box, o) > 0 for o in (*detections, *obstacles)):
            out.append("misplaced")
        else:
            under = _blocks_under(box, mask.shape, cell)
            if mask[under].any():
                out.append("few moving")
            elif valid is not None and valid[under].any():
                out.append("background")
            else:
                out.append("no confident")
    return tuple(out)
