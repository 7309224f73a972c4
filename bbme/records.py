"""One frame's findings as a JSON-ready record: what ``bbme detect --json`` writes and ``bbme ros2`` publishes.

Fields: ``frame`` (index in the stream, from 1), ``stamp_ns`` and ``stamp_s``
(the frame's timestamp, see :class:`bbme.sources.FrameSource`; ``null``
where the source has none), ``threshold``, ``obstacles`` (boxes ``x0, y0,
x1, y1`` in input pixels, exclusive ends, and their ``blocks``), the steering
``decision``, ``free`` intervals, ``target`` and ``offset`` (see
:class:`bbme.Steering`), ``time_s`` (the detector's wall time for the frame)
and ``latency_s`` (from the frame's arrival to its decision). Where the
detector reports tracks, ``tracks`` lists them (id, box, age, time to
contact, motion).
"""

from __future__ import annotations

import numbers

from .result import Result
from .steering import Steering

__all__ = ["frame_record", "track_record", "result_steering"]

_TRACK_FIELDS = ("track_id", "x0", "y0", "x1", "y1", "age", "ttc_frames", "ttc_s", "motion")


def _plain(value):
    """JSON-ready: enums to their values, NumPy scalars to Python numbers, boxes to dicts."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if hasattr(value, "value") and isinstance(getattr(value, "value"), (str, int)):
        return value.value
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        return float(value)
    if hasattr(value, "as_dict"):
        return {k: _plain(v) for k, v in value.as_dict().items()}
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return str(value)


def track_record(track) -> dict:
    """A track as a dict: its own ``as_dict()`` where it has one, else its known attributes."""
    if hasattr(track, "as_dict"):
        return _plain(track.as_dict())
    record = {name: _plain(getattr(track, name)) for name in _TRACK_FIELDS if hasattr(track, name)}
    box = getattr(track, "box", None)
    if box is not None:
        record["box"] = _plain(box)
    return record


def result_steering(result: Result, *, path_width: float = 0.3, margin: float = 0.0) -> Steering:
    """The result's own (possibly smoothed) steering where the detector gives one, else :func:`bbme.steer`."""
    from .steering import steer

    return getattr(result, "steering", None) or steer(result, path_width=path_width, margin=margin)


def frame_record(result: Result, steering: Steering, *, stamp_ns: int | None = None,
                 seconds: float | None = None, latency_s: float | None = None) -> dict:
    """The JSON-ready record of one frame (see the module docstring for the fields).

    Parameters
    ----------
    result : Result
    steering : Steering
        The decision for ``result``.
    stamp_ns : int or None, keyword-only
        The frame's timestamp in nanoseconds.
    seconds : float or None, keyword-only
        Detector wall time for the frame.
    latency_s : float or None, keyword-only
        From the frame's arrival to its decision.
    """
    if not isinstance(result, Result):
        raise TypeError(f"result must be a bbme.Result, got {type(result).__name__}")
    if not isinstance(steering, Steering):
        raise TypeError(f"steering must be a bbme.Steering, got {type(steering).__name__}")
    record = {
        "frame": result.frame_index,
        "stamp_ns": None if stamp_ns is None else int(stamp_ns),
        "stamp_s": None if stamp_ns is None else round(stamp_ns / 1e9, 9),
        "threshold": result.threshold,
        "obstacles": [o.as_dict() for o in result.obstacles],
        **steering.as_dict(),
    }
    if hasattr(result, "tracks"):
        record["tracks"] = [track_record(t) for t in result.tracks]
    if seconds is not None:
        record["time_s"] = round(seconds, 6)
    if latency_s is not None:
        record["latency_s"] = round(latency_s, 6)
    return record
