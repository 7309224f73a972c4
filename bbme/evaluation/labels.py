"""Motion labels from the boxes alone, where a recording's ground truth gives none.

The rule, per track, over the frames where it has a box (``docs/EVALUATION.md``):

* ``growth``: the least-squares slope of ``ln(box width)`` against time, per
  second. A walker at distance ``Z`` approaching at speed ``v`` grows at
  ``v / Z`` (0.2 per second at 1 m/s from 5 m).
* ``drift``: the least-squares slope, per second, of the box centre's
  offset from the image centre divided by the box width: sideways motion in
  body widths per second, which does not change as a walker comes nearer.
* ``approaching`` when the width grows by at least 10 % a second
  (``growth >= ln 1.1``), ``receding`` when it shrinks as fast
  (``growth <= -ln 1.1``); otherwise ``crossing`` when it drifts by at least
  half a body width a second; otherwise ``""`` (unknown: nearly still in
  the image, as a walker the camera follows is, which boxes cannot tell from
  a standing one). Growth comes first: a walker coming nearer on a diagonal
  is approaching.
* A track with boxes in fewer than :data:`MIN_FRAMES` frames gets ``""``.

Boxes cut by the image edge grow or shrink with the cut, not the walker:
give the labels in a file (``labels.txt``) where that matters.
"""

from __future__ import annotations

import math

import numpy as np

from .sequence import TruthBox

__all__ = ["GROWTH_PER_S", "DRIFT_WIDTHS_PER_S", "MIN_FRAMES", "motion_rates", "derive_labels"]

#: |d ln(width) / dt| at or above which a track approaches or recedes: 10 % a second.
GROWTH_PER_S = math.log(1.1)
#: Sideways drift, in box widths a second, at or above which a track is crossing.
DRIFT_WIDTHS_PER_S = 0.5
#: Tracks seen in fewer frames are left unlabelled.
MIN_FRAMES = 3


def _slope(t: np.ndarray, y: np.ndarray) -> float:
    t = t - t.mean()
    return float((t * (y - y.mean())).sum() / (t * t).sum())


def motion_rates(track: list[tuple[int, TruthBox]], *, fps: float, frame_width: int) -> tuple[float, float]:
    """``(growth, drift)`` of one track, per second, from its ``(frame index, box)`` pairs."""
    if len(track) < 2:
        raise ValueError(f"track must have boxes in at least 2 frames, got {len(track)}")
    t = np.array([index for index, _ in track], np.float64) / fps
    widths = np.array([box.width for _, box in track], np.float64)
    offsets = np.array([box.center_x - frame_width / 2 for _, box in track], np.float64) / widths
    return _slope(t, np.log(widths)), _slope(t, offsets)


def derive_labels(truth, *, fps: float, frame_width: int) -> dict[int, str]:
    """Track id -> label by the module's rule.

    Parameters
    ----------
    truth : mapping of frame index -> sequence of TruthBox
    fps : float
        Frame rate of the sequence.
    frame_width : int
        Image width in pixels.
    """
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    tracks: dict[int, list[tuple[int, TruthBox]]] = {}
    for index in sorted(truth):
        for box in truth[index]:
            tracks.setdefault(box.track_id, []).append((index, box))
    labels = {}
    for track_id, track in tracks.items():
        if len(track) < MIN_FRAMES:
            labels[track_id] = ""
            continue
        growth, drift = motion_rates(track, fps=fps, frame_width=frame_width)
        if growth >= GROWTH_PER_S:
            labels[track_id] = "approaching"
        elif growth <= -GROWTH_PER_S:
            labels[track_id] = "receding"
        elif abs(drift) >= DRIFT_WIDTHS_PER_S:
            labels[track_id] = "crossing"
        else:
            labels[track_id] = ""
    return labels
