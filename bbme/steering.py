"""Steering from detected obstacles: proceed into free space, if any exists.

The paper's robot needs only "rough information, such as the approximate
position of obstacles ... to proceed into free space". :func:`steer` turns a
frame's obstacle boxes into the free intervals across the image and one of
four decisions; ``docs/STEERING.md`` states the rule with examples.
"""

from __future__ import annotations

import enum
import math
import numbers
from dataclasses import dataclass

from .params import check_int
from .result import Obstacle, Result

__all__ = ["Decision", "Steering", "steer", "check_steering_options", "straight_band"]


class Decision(str, enum.Enum):
    """What the robot should do next; compares equal to its string value."""

    STRAIGHT = "straight"
    LEFT = "left"
    RIGHT = "right"
    STOP = "stop"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Steering:
    """A steering decision and the free space it was made from.

    Attributes
    ----------
    decision : Decision
        ``"straight"``, ``"left"``, ``"right"`` or ``"stop"``.
    free : tuple of (int, int)
        Free intervals ``(x0, x1)`` across the image in input pixels, ``x1``
        exclusive, left to right: the columns no (widened) obstacle covers.
    target : (int, int) or None
        The free interval the robot proceeds into; ``None`` for ``"stop"``.
    offset : int
        How far, in input pixels, the robot's path must shift to fit in
        ``target``: negative to the left, positive to the right, 0 for
        ``"straight"`` and ``"stop"``.
    path_width : int
        Width of free space the robot needs, in input pixels.
    frame_width : int
    """

    decision: Decision
    free: tuple[tuple[int, int], ...]
    target: tuple[int, int] | None
    offset: int
    path_width: int
    frame_width: int

    def as_dict(self) -> dict:
        """JSON-ready form: plain strings, ints and lists."""
        return {
            "decision": self.decision.value,
            "free": [list(interval) for interval in self.free],
            "target": None if self.target is None else list(self.target),
            "offset": self.offset,
        }


def _check_fraction(name: str, value, *, low: float, high: float, low_inclusive: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    value = float(value)
    too_low = value < low if low_inclusive else value <= low
    if not math.isfinite(value) or too_low or value > high:
        bound = "[" if low_inclusive else "("
        raise ValueError(f"{name} must be in {bound}{low}, {high}], got {value!r}")
    return value


def check_steering_options(*, path_width, margin) -> tuple[float, float]:
    """Validate :func:`steer`'s ``path_width`` and ``margin``; return them as floats."""
    return (_check_fraction("path_width", path_width, low=0.0, high=1.0, low_inclusive=False),
            _check_fraction("margin", margin, low=0.0, high=1.0, low_inclusive=True))


def straight_band(frame_width: int, path_width: float) -> tuple[int, int]:
    """The columns ``(x0, x1)`` of the robot's path straight ahead (rule 2 of :func:`steer`), ``x1`` exclusive."""
    need = min(frame_width, max(1, math.ceil(path_width * frame_width)))
    left = (frame_width - need) // 2
    return left, left + need


def _obstacle_spans(obstacles, frame_width: int, margin_px: int) -> list[tuple[int, int]]:
    """Horizontal extents of the obstacles, widened by ``margin_px``, clipped and merged."""
    if isinstance(obstacles, (str, bytes)) or not hasattr(obstacles, "__iter__"):
        raise TypeError(f"obstacles must be a sequence of Obstacle, got {type(obstacles).__name__}")
    spans = []
    for i, obstacle in enumerate(obstacles):
        if not isinstance(obstacle, Obstacle):
            raise TypeError(f"obstacles[{i}] must be an Obstacle, got {type(obstacle).__name__} {obstacle!r}")
        x0 = max(0, obstacle.x0 - margin_px)
        x1 = min(frame_width, obstacle.x1 + margin_px)
        if x1 > x0:
            spans.append((x0, x1))
    spans.sort()
    merged: list[tuple[int, int]] = []
    for x0, x1 in spans:
        if merged and x0 <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], x1))
        else:
            merged.append((x0, x1))
    return merged


def free_intervals(obstacles, frame_width: int, *, margin: int = 0) -> tuple[tuple[int, int], ...]:
    """The columns of a ``frame_width``-wide image that no obstacle covers.

    Parameters
    ----------
    obstacles : sequence of Obstacle
    frame_width : int
        Image width in input pixels.
    margin : int
        Pixels added to each side of every obstacle before it blocks columns.

    Returns
    -------
    tuple of (x0, x1)
        Non-empty free intervals, left to right, ``x1`` exclusive.
    """
    frame_width = check_int("frame_width", frame_width, minimum=1)
    margin = check_int("margin", margin, minimum=0)
    free = []
    start = 0
    for x0, x1 in _obstacle_spans(obstacles, frame_width, margin):
        if x0 > start:
            free.append((start, x0))
        start = max(start, x1)
    if start < frame_width:
        free.append((start, frame_width))
    return tuple(free)


def steer(result_or_obstacles, frame_width: int | None = None, *, path_width: float = 0.3,
          margin: float = 0.0) -> Steering:
    """Decide where to go from one frame's obstacles: proceed into free space.

    The rule, in input pixels across the image of width ``W``:

    1. Every obstacle blocks its columns ``x0 .. x1``, widened on each side by
       ``margin * W`` (clearance); the uncovered columns form the *free
       intervals*.
    2. The robot's path straight ahead is the centred band of width
       ``P = ceil(path_width * W)`` (its left edge at ``(W - P) // 2``).
       If that band lies inside one free interval, the decision is
       ``"straight"``.
    3. Otherwise a free interval at least ``P`` wide is *passable*. For each
       one, the band is shifted by the smallest amount that puts it inside the
       interval; the passable interval needing the smallest shift is the
       target (ties: the wider interval, then the one on the left). A shift to
       the left means ``"left"``, to the right ``"right"``.
    4. With no passable interval the decision is ``"stop"``.

    Parameters
    ----------
    result_or_obstacles : Result or sequence of Obstacle
        A detector result (its ``obstacles`` and frame width are used), or
        obstacle boxes in input pixels together with ``frame_width``.
    frame_width : int or None
        Image width in input pixels; required with a sequence of obstacles,
        and when given with a Result it must match the Result's.
    path_width : float, keyword-only
        Fraction of the image width the robot needs to pass, in (0, 1]
        (default 0.3).
    margin : float, keyword-only
        Clearance added to each side of every obstacle, as a fraction of the
        image width, in [0, 1] (default 0).

    Returns
    -------
    Steering

    Examples
    --------
    >>> steer([Obstacle(250, 100, 400, 480)], 640).decision
    <Decision.LEFT: 'left'>
    """
    if isinstance(result_or_obstacles, Result):
        result = result_or_obstacles
        if len(result.frame_shape) < 2:
            raise ValueError("result must carry its frame_shape (H, W[, 3]) to be steered from, got ()")
        width = result.frame_width
        if frame_width is not None and check_int("frame_width", frame_width, minimum=1) != width:
            raise ValueError(f"frame_width must match the result's frame width {width}, got {frame_width}")
        obstacles = result.obstacles
    else:
        if frame_width is None:
            raise TypeError("frame_width is required when steering from a sequence of obstacles")
        width = check_int("frame_width", frame_width, minimum=1)
        obstacles = result_or_obstacles
    path_width = _check_fraction("path_width", path_width, low=0.0, high=1.0, low_inclusive=False)
    margin = _check_fraction("margin", margin, low=0.0, high=1.0, low_inclusive=True)

    straight_left, straight_right = straight_band(width, path_width)
    need = straight_right - straight_left
    margin_px = int(round(margin * width))
    free = free_intervals(obstacles, width, margin=margin_px)

    best = None  # (|shift|, -interval width, shift, interval)
    for x0, x1 in free:
        if x1 - x0 < need:
            continue
        # Left edge of the band nearest straight ahead that still fits in [x0, x1).
        left = min(max(straight_left, x0), x1 - need)
        shift = left - straight_left
        key = (abs(shift), -(x1 - x0), shift, (x0, x1))
        if best is None or key < best:
            best = key
    if best is None:
        return Steering(Decision.STOP, free, None, 0, need, width)
    _, _, shift, target = best
    if shift == 0:
        decision = Decision.STRAIGHT
    else:
        decision = Decision.LEFT if shift < 0 else Decision.RIGHT
    return Steering(decision, free, target, shift, need, width)
