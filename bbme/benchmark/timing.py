"""Timing: the host clock around calls, the device's own clock (events), and a loaded machine.

Every figure of a measurement comes from :func:`time_calls`: per call the
host's ``time.perf_counter`` around it, everything untimed (the next frames)
done before it. :class:`Timing` turns those into the median, the 50th and
99th percentiles (the latency of a call: frame in, obstacles out), the
fastest and the slowest. Device time, where a device has a clock of its own,
is taken with its events (:func:`device_clock`): CUDA events through Warp,
OpenCL profiling markers.
"""

from __future__ import annotations

import math
import statistics
import subprocess
import sys
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable

__all__ = ["Timing", "time_calls", "warm_up", "frame_count", "frames_to_time", "device_clock", "busy_cores"]


def _nothing() -> None:
    return None


@dataclass(frozen=True)
class Timing:
    """Seconds of each timed call, summarised in milliseconds."""

    count: int
    median_ms: float
    p50_ms: float
    p99_ms: float
    min_ms: float
    max_ms: float

    @classmethod
    def of(cls, seconds: list[float]) -> "Timing":
        """Percentiles by nearest rank: p99 of fewer than 100 calls is the slowest but ``n // 100``."""
        if not seconds:
            raise ValueError("seconds must hold at least one time, got none")
        ordered = sorted(seconds)

        def rank(p: float) -> float:
            return ordered[max(0, math.ceil(p / 100 * len(ordered)) - 1)] * 1e3

        return cls(count=len(ordered), median_ms=statistics.median(ordered) * 1e3, p50_ms=rank(50),
                   p99_ms=rank(99), min_ms=ordered[0] * 1e3, max_ms=ordered[-1] * 1e3)


def time_calls(call: Callable[[], object], count: int, before: Callable[[], object] = _nothing) -> list[float]:
    """Seconds of each of ``count`` calls of ``call``; ``before`` runs untimed ahead of each."""
    times = []
    clock = time.perf_counter
    for _ in range(count):
        before()
        start = clock()
        call()
        times.append(clock() - start)
    return times


def warm_up(call: Callable[[], object], budget_s: float, before: Callable[[], object] = _nothing) -> float:
    """Run calls untimed for a tenth of ``budget_s``, two at least; the median seconds of a call after the first.

    The first call may compile, allocate or wake a GPU's clocks. A first call
    slower than the whole budget is run once only (and is the estimate).
    """
    first = time_calls(call, 1, before)[0]
    if first > budget_s:
        return first
    times, spent = [], first
    while not times or spent < budget_s / 10:
        times += time_calls(call, 1, before)
        spent += times[-1]
    return statistics.median(times)


def frame_count(budget_s: float, per_call_s: float, *, minimum: int = 2, maximum: int = 2000,
                fixed: int | None = None) -> int:
    """Calls that fit ``budget_s`` at ``per_call_s`` each, within [minimum, maximum]; ``fixed`` if given."""
    if fixed is not None:
        return fixed
    return max(minimum, min(maximum, int(budget_s / max(per_call_s, 1e-6))))


# -- device clocks ------------------------------------------------------------------------------
class _WarpEvents:
    """CUDA events on the device's current stream, through Warp."""

    def __init__(self, stream):
        import warp as wp

        self._wp = wp
        self._device = stream.device

    def mark(self):
        wp = self._wp
        return wp.get_stream(self._device).record_event(wp.Event(self._device, enable_timing=True))

    def seconds(self, start, end) -> float:
        return self._wp.get_event_elapsed_time(start, end, synchronize=True) / 1e3

    @contextmanager
    def active(self):
        yield self


class _OpenCLMarkers:
    """Markers on a profiling queue that the stream uses meanwhile (:meth:`OpenCLStream.profiled`)."""

    def __init__(self, stream):
        import pyopencl as cl

        self._cl = cl
        self._stream = stream

    def mark(self):
        return self._cl.enqueue_marker(self._stream.queue)

    def seconds(self, start, end) -> float:
        end.wait()
        return (end.profile.end - start.profile.start) * 1e-9

    @contextmanager
    def active(self):
        with self._stream.profiled():
            yield self


def _warp_clock(stream):
    return _WarpEvents(stream) if getattr(stream, "is_cuda", False) else None


def _opencl_clock(stream):
    return _OpenCLMarkers(stream) if hasattr(stream, "profiled") else None


#: backend family -> the device clock of one of its streams (None where the device is the host
#: and its clock is the host's).
DEVICE_CLOCKS: dict[str, Callable] = {"warp": _warp_clock, "opencl": _opencl_clock}


def device_clock(stream):
    """The device's own clock for ``stream``, or None (host backends; Warp on the CPU).

    A clock offers ``mark()`` (an event enqueued now), ``seconds(start, end)``
    (device time between two marks, waiting for the second) and ``active()``,
    a context within which marks may be made.
    """
    make = DEVICE_CLOCKS.get(stream.backend.family)
    return make(stream) if make is not None else None


# -- load -----------------------------------------------------------------------------------------
@contextmanager
def busy_cores(count: int):
    """``count`` other processes, each keeping one core busy (a robot's other software), for the duration."""
    spinners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        time.sleep(0.05 if spinners else 0)  # let them start spinning before anything is timed
        yield
    finally:
        for process in spinners:
            process.terminate()
        for process in spinners:
            process.wait(timeout=10)


def frames_to_time(call: Callable[[], object], budget_s: float, *, minimum: int = 2, maximum: int = 2000,
                   before: Callable[[], object] = _nothing) -> int:
    """Warm up with :func:`warm_up` and return how many calls fit ``budget_s`` (at least ``minimum``)."""
    return frame_count(budget_s, warm_up(call, budget_s, before), minimum=minimum, maximum=maximum)
