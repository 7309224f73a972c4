"""Deliver a recording's frames at the pace they were recorded, by their timestamps."""

from __future__ import annotations

import time
from typing import Callable, Iterable, Iterator

from .base import TimedFrame

__all__ = ["paced"]


def paced(frames: Iterable[TimedFrame], *, on_missing: Callable[[], None] | None = None,
          clock: Callable[[], float] = time.monotonic,
          sleep: Callable[[float], None] = time.sleep) -> Iterator[TimedFrame]:
    """Yield ``frames`` no sooner than their stamps say, counted from the first.

    A frame that comes late (slow decoding or detection) is yielded at once
    and the pace is kept from there on: frames are never dropped to catch up.
    Frames without a stamp are yielded unpaced; ``on_missing`` is called once
    when the first of them comes.
    """
    start = first = None
    warned = False
    for item in frames:
        stamp_ns = item[1]
        if stamp_ns is None:
            if not warned and on_missing is not None:
                on_missing()
            warned = True
        else:
            now = clock()
            if start is None:
                start, first = now, stamp_ns
            else:
                wait = start + (stamp_ns - first) / 1e9 - now
                if wait > 0:
                    sleep(wait)
                elif wait < -0.25:
                    start -= wait  # behind: keep the pace from here instead of rushing
        yield item
