"""One frame's findings as a JSON-ready record: what ``bbme detect --json`` writes and ``bbme ros2`` publishes.

Fields: ``frame`` (index in the stream, from 1), ``stamp_ns`` and ``stamp_s``
(the frame's timestamp, see :class:`bbme.sources.FrameSource`; ``null``
where the source has none), ``threshold``, ``obstacles`` (boxes ``x0, y0,
x1, y1`` in input pixels, exclusive ends, and their ``blocks``), the steering
``decision``, ``free`` intervals, ``target`` and ``offset`` (see
:class:`bbme.Steering`), ``time_s`` (the detector's wall time for the frame)
and ``latency_s`` (from the frame's arrival to its decision). ``tracks``
lists the live tracks of presets that track (:meth:`bbme.Track.as_dict`: id,
box, age, confirmed, velocity, expansion, time to contact, motion); it is
empty for the ``paper`` preset.
"""

from __future__ import annotations

from .result import Result

__all__ = ["frame_record"]


def frame_record(result: Result, *, stamp_ns: int | None = None, seconds: float | None = None,
                 latency_s: float | None = None) -> dict:
    """The JSON-ready record of one frame (see the module docstring for the fields).

    Parameters
    ----------
    result : Result
        Its obstacles, tracks and steering decision.
    stamp_ns : int or None, keyword-only
        The frame's timestamp in nanoseconds.
    seconds : float or None, keyword-only
        Detector wall time for the frame.
    latency_s : float or None, keyword-only
        From the frame's arrival to its decision.
    """
    if not isinstance(result, Result):
        raise TypeError(f"result must be a bbme.Result, got {type(result).__name__}")
    record = {
        "frame": result.frame_index,
        "stamp_ns": None if stamp_ns is None else int(stamp_ns),
        "stamp_s": None if stamp_ns is None else round(stamp_ns / 1e9, 9),
        "threshold": result.threshold,
        "obstacles": [o.as_dict() for o in result.obstacles],
        **result.steering.as_dict(),
        "tracks": [t.as_dict() for t in result.tracks],
    }
    if seconds is not None:
        record["time_s"] = round(seconds, 6)
    if latency_s is not None:
        record["latency_s"] = round(latency_s, 6)
    return record
