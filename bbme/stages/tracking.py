"""Tracking: obstacles followed from frame to frame (``docs/ALGORITHM.md`` step 14).

Each frame's obstacle boxes are associated with the tracks of earlier frames
by the overlap of each track's predicted box, one to one
(:func:`scipy.optimize.linear_sum_assignment`). A track's centre column and
width follow a constant-velocity Kalman filter each, so a track knows its
velocity across the image and how fast it grows; growth gives the time to
contact, ``width / (d width / dt)`` (an object approaching at constant speed
doubles its width when half its distance is left). A track is *confirmed*
after ``confirm_hits`` detections within its last ``confirm_window`` frames,
and kept (predicted forward) through up to ``max_misses`` frames without one.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..result import Obstacle

__all__ = ["Track", "Tracker", "box_iou"]

#: Growth below this fraction of the width per frame is not measurable from block-sized boxes.
MIN_EXPANSION = 0.002


def box_iou(a: Obstacle, b: Obstacle) -> float:
    """Intersection over union of two boxes' areas."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / (a.area + b.area - inter)


class _ConstantVelocity:
    """A 1-D constant-velocity Kalman filter: state (value, rate per frame)."""

    def __init__(self, value: float, *, measurement_sd: float, acceleration_sd: float):
        self.x = np.array([value, 0.0])
        self.p = np.diag([measurement_sd ** 2, (measurement_sd / 2) ** 2])
        self.r = measurement_sd ** 2
        # Piecewise-constant white acceleration over one frame.
        q = acceleration_sd ** 2
        self.q = q * np.array([[0.25, 0.5], [0.5, 1.0]])

    def predict(self) -> float:
        f = np.array([[1.0, 1.0], [0.0, 1.0]])
        self.x = f @ self.x
        self.p = f @ self.p @ f.T + self.q
        return float(self.x[0])

    def update(self, value: float) -> None:
        innovation = value - self.x[0]
        s = self.p[0, 0] + self.r
        gain = self.p[:, 0] / s
        self.x = self.x + gain * innovation
        self.p = self.p - np.outer(gain, self.p[0, :])

    @property
    def value(self) -> float:
        return float(self.x[0])

    @property
    def rate(self) -> float:
        return float(self.x[1])


@dataclass
class Track:
    """One obstacle followed over frames.

    Attributes
    ----------
    track_id : int
        Unique within a detector's stream, from 1.
    box : Obstacle
        The track's current box, input pixels (filtered centre and width; rows from the last detection).
    age : int
        Frames since the track began.
    hits : int
        Frames in which a detection was associated with it.
    misses : int
        Consecutive frames without one, up to now.
    confirmed : bool
    velocity : float
        Centre column's speed across the image, input pixels per frame (positive to the right).
    expansion : float
        Relative growth of the width per frame (positive: growing, approaching).
    ttc_frames, ttc_s : float or None
        Time to contact from the growth, in frames and (when the frame rate is known) seconds;
        ``None`` unless the track grows measurably.
    motion : str
        ``"approaching"``, ``"receding"``, ``"crossing"``, or ``""`` while too little is known.
    """

    track_id: int
    box: Obstacle
    age: int = 0
    hits: int = 1
    misses: int = 0
    confirmed: bool = False
    velocity: float = 0.0
    expansion: float = 0.0
    ttc_frames: float | None = None
    ttc_s: float | None = None
    motion: str = ""
    _centre: _ConstantVelocity | None = field(default=None, repr=False, compare=False)
    _width: _ConstantVelocity | None = field(default=None, repr=False, compare=False)
    _recent: deque = field(default_factory=deque, repr=False, compare=False)

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "id": self.track_id, **self.box.as_dict(), "age": self.age, "confirmed": self.confirmed,
            "velocity": round(self.velocity, 3), "expansion": round(self.expansion, 5),
            "ttc_frames": None if self.ttc_frames is None else round(self.ttc_frames, 2),
            "ttc_s": None if self.ttc_s is None else round(self.ttc_s, 3), "motion": self.motion,
        }


class Tracker:
    """Associates each frame's obstacles with tracks; see the module docstring.

    Parameters
    ----------
    cell : int
        Size of one block in input pixels (``block_size * scale``): the
        boxes' resolution, taken as the measurement noise of their edges.
    confirm_hits, confirm_window : int
        Detections needed within the last frames for a track to be confirmed.
    max_misses : int
        Frames a track is kept without a detection.
    min_iou : float
        Overlap a detection needs with a track's predicted box to continue it.
    fps : float or None
        Frame rate, for times to contact in seconds.
    """

    def __init__(self, *, cell: int, confirm_hits: int, confirm_window: int, max_misses: int,
                 min_iou: float, fps: float | None):
        self.cell = cell
        self.confirm_hits = confirm_hits
        self.confirm_window = confirm_window
        self.max_misses = max_misses
        self.min_iou = min_iou
        self.fps = fps
        self.tracks: list[Track] = []
        self._next_id = 1

    def reset(self) -> None:
        self.tracks = []
        self._next_id = 1

    def update(self, detections: list[Obstacle]) -> list[Track]:
        """Advance one frame with its ``detections``; returns the live tracks (confirmed or not)."""
        predicted = [self._predict(track) for track in self.tracks]
        pairs = self._associate(predicted, detections)
        matched_tracks = {t for t, _ in pairs}
        matched_detections = {d for _, d in pairs}
        for t, d in pairs:
            self._correct(self.tracks[t], detections[d])
        survivors = []
        for index, track in enumerate(self.tracks):
            if index not in matched_tracks:
                track.misses += 1
                track._recent.append(False)
                track.box = predicted[index]
            while len(track._recent) > self.confirm_window:
                track._recent.popleft()
            if not track.confirmed and sum(track._recent) >= self.confirm_hits:
                track.confirmed = True
            if track.misses <= (self.max_misses if track.confirmed else self.confirm_window - self.confirm_hits):
                survivors.append(track)
        for d, detection in enumerate(detections):
            if d not in matched_detections:
                survivors.append(self._start(detection))
        self.tracks = survivors
        for track in self.tracks:
            self._describe(track)
        return list(self.tracks)

    # -- steps ---------------------------------------------------------------
    def _start(self, detection: Obstacle) -> Track:
        sd = self.cell / 2
        track = Track(self._next_id, detection,
                      _centre=_ConstantVelocity(detection.center_x, measurement_sd=sd, acceleration_sd=sd / 2),
                      _width=_ConstantVelocity(detection.width, measurement_sd=sd, acceleration_sd=sd / 4))
        track._recent.append(True)
        if self.confirm_hits <= 1:
            track.confirmed = True
        self._next_id += 1
        return track

    def _predict(self, track: Track) -> Obstacle:
        track.age += 1
        centre = track._centre.predict()
        width = max(track._width.predict(), 1.0)
        return Obstacle(x0=int(round(centre - width / 2)), y0=track.box.y0,
                        x1=int(round(centre + width / 2)), y1=track.box.y1, blocks=track.box.blocks)

    def _associate(self, predicted: list[Obstacle], detections: list[Obstacle]) -> list[tuple[int, int]]:
        if not predicted or not detections:
            return []
        overlap = np.array([[box_iou(p, d) for d in detections] for p in predicted])
        rows, cols = linear_sum_assignment(-overlap)
        return [(int(r), int(c)) for r, c in zip(rows, cols) if overlap[r, c] >= self.min_iou]

    def _correct(self, track: Track, detection: Obstacle) -> None:
        track._centre.update(detection.center_x)
        track._width.update(detection.width)
        track.hits += 1
        track.misses = 0
        track._recent.append(True)
        centre, width = track._centre.value, max(track._width.value, 1.0)
        track.box = Obstacle(x0=int(round(centre - width / 2)), y0=detection.y0,
                             x1=int(round(centre + width / 2)), y1=detection.y1, blocks=detection.blocks)

    def _describe(self, track: Track) -> None:
        width = max(track._width.value, 1.0)
        track.velocity = track._centre.rate
        track.expansion = track._width.rate / width
        grows = track.expansion > MIN_EXPANSION and track.hits >= self.confirm_hits
        track.ttc_frames = 1.0 / track.expansion if grows else None
        track.ttc_s = track.ttc_frames / self.fps if grows and self.fps else None
        lateral = abs(track.velocity) / width
        if track.hits < self.confirm_hits or max(lateral, abs(track.expansion)) <= MIN_EXPANSION:
            track.motion = ""
        elif lateral > abs(track.expansion):
            track.motion = "crossing"
        else:
            track.motion = "approaching" if track.expansion > 0 else "receding"
