"""Tracking: obstacles followed from frame to frame (``docs/ALGORITHM.md`` step 14).

Each frame's obstacle boxes are associated with the tracks of earlier frames
by the overlap of each track's predicted box, one to one
(:func:`scipy.optimize.linear_sum_assignment`). A track's centre column
follows a constant-velocity Kalman filter, so a track knows its velocity
across the image. Its growth gives the time to contact, ``width / (d width
/ dt)`` (an object approaching at constant speed doubles its width when half
its distance is left), from the Theil-Sen line through the inverse widths of
its last whole boxes since it was confirmed (:mod:`.growth`: ``1 / width``
falls linearly to 0 at contact), which block-sized jumps do not move; the
time to contact reported is the latest that the line's confidence bound
allows. A box cut by the frame's
left or right edge (a walker entering or leaving the view) grows and shrinks
without coming nearer: its width is not measured until the box is whole,
and then from afresh. A track is *confirmed*
after ``confirm_hits`` detections within its last ``confirm_window`` frames,
and kept (predicted forward) through up to ``max_misses`` frames without one.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..result import Obstacle
from .growth import theil_sen

__all__ = ["Track", "Tracker", "box_iou"]

#: Growth below this fraction of the width per frame is not measurable from block-sized boxes.
MIN_EXPANSION = 0.002

#: Whole-box widths a track keeps for its growth: a third of a second at 30 fps, long enough
#: for the median slope to outvote a block's jump, short enough to follow a walker's approach.
GROWTH_WINDOW = 10


def box_iou(a: Obstacle, b: Obstacle) -> float:
    """Intersection over union of two boxes' areas."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / (a.area + b.area - inter)


class _ConstantVelocity:
    """A 1-D constant-velocity Kalman filter: state (value, rate per frame), covariance [[a, b], [b, c]].

    Written out in plain floats: the 2 x 2 algebra costs less so than as NumPy arrays.
    """

    def __init__(self, value: float, *, measurement_sd: float, acceleration_sd: float):
        self.x, self.v = float(value), 0.0
        self.a, self.b, self.c = measurement_sd ** 2, 0.0, (measurement_sd / 2) ** 2
        self.r = measurement_sd ** 2
        # Piecewise-constant white acceleration over one frame: q * [[1/4, 1/2], [1/2, 1]].
        self.q = acceleration_sd ** 2

    def predict(self) -> float:
        self.x += self.v
        a, b, c, q = self.a, self.b, self.c, self.q
        self.a = a + 2 * b + c + q / 4
        self.b = b + c + q / 2
        self.c = c + q
        return self.x

    def update(self, value: float) -> None:
        innovation = value - self.x
        s = self.a + self.r
        k0, k1 = self.a / s, self.b / s
        self.x += k0 * innovation
        self.v += k1 * innovation
        a, b, c = self.a, self.b, self.c
        self.a, self.b, self.c = a - k0 * a, b - k0 * b, c - k1 * b

    @property
    def rate(self) -> float:
        return self.v


@dataclass(frozen=True)
class Track:
    """One obstacle followed over frames, as it stands in one frame.

    Attributes
    ----------
    track_id : int
        Unique within a detector's stream, from 1.
    box : Obstacle
        The track's box in this frame, input pixels: the detection associated
        with it, or in a frame without one, the last one moved by the
        track's velocity.
    age : int
        Frames since the track began (0 in its first frame).
    hits : int
        Frames in which a detection was associated with it.
    misses : int
        Consecutive frames without one, up to this frame.
    confirmed : bool
    velocity : float
        Centre column's speed across the image, input pixels per frame (positive to the right).
    expansion : float
        Relative growth of the width per frame (positive: growing, approaching), from the
        Theil-Sen line through ``1 / width`` of the last :data:`GROWTH_WINDOW` boxes, since the
        track was confirmed, that the frame's edges do not cut; 0 until ``confirm_hits`` such
        widths have been measured. ``1 / expansion`` is the likeliest time to contact in frames.
    ttc_frames, ttc_s : float or None
        Time to contact, in frames and (when the frame rate is known) seconds: the latest
        contact the growth allows at 95 % (Sen's bound of that line's slope), so that a stop
        waits for evidence; ``None`` unless that bound is growth of more than 0.2 % a frame.
    motion : str
        ``"approaching"``, ``"receding"``, ``"crossing"``, or ``""`` while too little is known.
    """

    track_id: int
    box: Obstacle
    age: int
    hits: int
    misses: int
    confirmed: bool
    velocity: float
    expansion: float
    ttc_frames: float | None
    ttc_s: float | None
    motion: str

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "id": self.track_id, **self.box.as_dict(), "age": self.age, "confirmed": self.confirmed,
            "velocity": round(self.velocity, 3), "expansion": round(self.expansion, 5),
            "ttc_frames": None if self.ttc_frames is None else round(self.ttc_frames, 2),
            "ttc_s": None if self.ttc_s is None else round(self.ttc_s, 3), "motion": self.motion,
        }


@dataclass
class _State:
    """A track's memory between frames."""

    track_id: int
    box: Obstacle
    centre: _ConstantVelocity
    recent: deque = field(default_factory=deque)
    # (age, width) of whole boxes since the last one the frame cut
    widths: deque = field(default_factory=lambda: deque(maxlen=GROWTH_WINDOW))
    age: int = 0
    hits: int = 1
    misses: int = 0
    confirmed: bool = False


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
    extent : int or None
        Input-pixel column where the block grid ends: a box reaching column 0
        or ``extent`` is cut by the frame, and its width says nothing of its
        distance. ``None``: no box is taken as cut.
    """

    def __init__(self, *, cell: int, confirm_hits: int, confirm_window: int, max_misses: int,
                 min_iou: float, fps: float | None, extent: int | None = None):
        self.cell = cell
        self.extent = extent
        self.confirm_hits = confirm_hits
        self.confirm_window = confirm_window
        self.max_misses = max_misses
        self.min_iou = min_iou
        self.fps = fps
        self._states: list[_State] = []
        self._next_id = 1

    def reset(self) -> None:
        self._states = []
        self._next_id = 1

    def update(self, detections: list[Obstacle]) -> list[Track]:
        """Advance one frame with its ``detections``; returns the live tracks (confirmed or not), oldest first."""
        predicted = [self._predict(state) for state in self._states]
        pairs = self._associate(predicted, detections)
        matched_states = {t for t, _ in pairs}
        matched_detections = {d for _, d in pairs}
        for t, d in pairs:
            self._correct(self._states[t], detections[d])
        survivors = []
        for index, state in enumerate(self._states):
            if index not in matched_states:
                state.misses += 1
                state.recent.append(False)
                state.box = predicted[index]
            while len(state.recent) > self.confirm_window:
                state.recent.popleft()
            if not state.confirmed and sum(state.recent) >= self.confirm_hits:
                state.confirmed = True
            if index in matched_states and state.confirmed:
                self._measure_width(state, state.box)
            if state.misses <= (self.max_misses if state.confirmed else self.confirm_window - self.confirm_hits):
                survivors.append(state)
        for d, detection in enumerate(detections):
            if d not in matched_detections:
                survivors.append(self._start(detection))
        self._states = survivors
        return [self._snapshot(state) for state in self._states]

    # -- steps ---------------------------------------------------------------
    def _start(self, detection: Obstacle) -> _State:
        # A box's edges are known to about a block, its centre to half a block; people accelerate slowly against that.
        half = self.cell / 2
        state = _State(self._next_id, detection,
                       centre=_ConstantVelocity(detection.center_x, measurement_sd=half, acceleration_sd=half / 4))
        state.recent.append(True)
        state.confirmed = self.confirm_hits <= 1
        if state.confirmed:
            self._measure_width(state, detection)
        self._next_id += 1
        return state

    def _cut(self, detection: Obstacle) -> bool:
        return self.extent is not None and (detection.x0 <= 0 or detection.x1 >= self.extent)

    def _predict(self, state: _State) -> Obstacle:
        """Advance the filters one frame; the box they predict, for association and for a frame without detection.

        The box moves with the centre's velocity but keeps its last width: growth
        extrapolated over frames without evidence would inflate it.
        """
        state.age += 1
        centre = state.centre.predict()
        shift = int(round(centre - state.box.center_x))
        return Obstacle(x0=state.box.x0 + shift, y0=state.box.y0, x1=state.box.x1 + shift, y1=state.box.y1,
                        blocks=state.box.blocks)

    def _associate(self, predicted: list[Obstacle], detections: list[Obstacle]) -> list[tuple[int, int]]:
        if not predicted or not detections:
            return []
        overlap = np.array([[box_iou(p, d) for d in detections] for p in predicted])
        rows, cols = linear_sum_assignment(-overlap)
        return [(int(r), int(c)) for r, c in zip(rows, cols) if overlap[r, c] >= self.min_iou]

    def _correct(self, state: _State, detection: Obstacle) -> None:
        state.centre.update(detection.center_x)
        state.hits += 1
        state.misses = 0
        state.recent.append(True)
        state.box = detection

    def _measure_width(self, state: _State, detection: Obstacle) -> None:
        """Called from confirmation on: before it, a box grows as its region forms, whatever the object does."""
        if self._cut(detection):
            state.widths.clear()  # the next whole box measures growth afresh
        else:
            state.widths.append((state.age, detection.width))

    def _snapshot(self, state: _State) -> Track:
        velocity = state.centre.rate
        expansion, ttc_frames = 0.0, None
        width = float(max(state.box.width, 1))
        if len(state.widths) >= self.confirm_hits:
            ages, widths = np.array(state.widths, dtype=np.float64).T
            inverse = theil_sen(ages, 1.0 / widths)
            # Past its zero the line says contact is now: no box is wider than the frame.
            width = 1.0 / max(inverse.level, 1.0 / (self.extent or 1e6))
            expansion = -inverse.slope * width
            slowest = None if inverse.upper is None else -inverse.upper * width  # the growth's 95 % lower bound
            if slowest is not None and slowest > MIN_EXPANSION:
                ttc_frames = 1.0 / slowest
        ttc_s = ttc_frames / self.fps if ttc_frames is not None and self.fps else None
        lateral = abs(velocity) / width
        if state.hits < self.confirm_hits or max(lateral, abs(expansion)) <= MIN_EXPANSION:
            motion = ""
        elif lateral > abs(expansion):
            motion = "crossing"
        else:
            motion = "approaching" if expansion > 0 else "receding"
        return Track(track_id=state.track_id, box=state.box, age=state.age, hits=state.hits, misses=state.misses,
                     confirmed=state.confirmed, velocity=velocity, expansion=expansion, ttc_frames=ttc_frames,
                     ttc_s=ttc_s, motion=motion)
