"""Steering with hysteresis: a decision changes only once the new one has held (``docs/ALGORITHM.md`` step 15)."""

from __future__ import annotations

from dataclasses import replace

from ..result import Obstacle
from ..steering import Decision, Steering, steer, straight_band
from .tracking import Track

__all__ = ["SteeringFilter"]


class SteeringFilter:
    """Smooths the frame-by-frame steering decision of :func:`bbme.steer`.

    A new decision replaces the current one once :func:`bbme.steer` has
    given it for ``hold`` consecutive frames. One exception acts at once: a
    confirmed track in the robot's path (overlapping the straight-ahead band)
    whose time to contact is below ``stop_ttc_s`` seconds (or
    ``stop_ttc_frames`` frames when the frame rate is unknown) stops the
    robot in that same frame.

    Parameters
    ----------
    hold : int
        Frames a new decision must persist before it is taken (1: no smoothing).
    path_width, margin : float
        As for :func:`bbme.steer`.
    stop_ttc_s, stop_ttc_frames : float
        The imminent-obstacle limit, in seconds and in frames.
    """

    def __init__(self, *, hold: int, path_width: float, margin: float, stop_ttc_s: float,
                 stop_ttc_frames: float):
        self.hold = hold
        self.path_width = path_width
        self.margin = margin
        self.stop_ttc_s = stop_ttc_s
        self.stop_ttc_frames = stop_ttc_frames
        self.reset()

    def reset(self) -> None:
        self._current: Steering | None = None
        self._candidate: Decision | None = None
        self._streak = 0

    def imminent(self, tracks: list[Track], frame_width: int) -> list[Track]:
        """Confirmed tracks in the straight-ahead band whose time to contact is below the limit."""
        if not tracks:
            return []
        band = straight_band(frame_width, self.path_width)
        x0, x1 = band
        close = []
        for track in tracks:
            if not track.confirmed or track.box.x1 <= x0 or track.box.x0 >= x1:
                continue
            if track.ttc_s is not None and track.ttc_s < self.stop_ttc_s:
                close.append(track)
            elif track.ttc_s is None and track.ttc_frames is not None and track.ttc_frames < self.stop_ttc_frames:
                close.append(track)
        return close

    def update(self, obstacles: list[Obstacle], tracks: list[Track], frame_width: int) -> Steering:
        """The smoothed decision for this frame's ``obstacles`` (and ``tracks``, for the imminent stop)."""
        raw = steer(obstacles, frame_width, path_width=self.path_width, margin=self.margin)
        if self.imminent(tracks, frame_width):
            stop = replace(raw, decision=Decision.STOP, target=None, offset=0)
            self._current, self._candidate, self._streak = stop, None, 0
            return stop
        if self._current is None or raw.decision == self._current.decision:
            self._current, self._candidate, self._streak = raw, None, 0
            return raw
        if raw.decision == self._candidate:
            self._streak += 1
        else:
            self._candidate, self._streak = raw.decision, 1
        if self._streak >= self.hold:
            self._current, self._candidate, self._streak = raw, None, 0
            return raw
        # Keep the current decision (and where it was heading), with this frame's free space.
        return replace(raw, decision=self._current.decision, target=self._current.target,
                       offset=self._current.offset)
