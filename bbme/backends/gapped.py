"""A time baseline between the frames compared: ``gap`` streams that take the frames in turn.

A walker 8 m away crossing at walking pace moves about a pixel between two
frames of a 30 fps camera at the paper's 320 x 240: too little for a search in
whole pixels to tell from the background. Comparing each frame with the one
``gap`` frames before it makes the baseline a fixed time rather than one frame,
whatever the frame rate (``docs/ALGORITHM.md`` step 10a). It needs no kernel
of its own: ``gap`` ordinary streams of the same geometry each hold their own
previous frame, and frame ``t`` goes to stream ``(t - 1) % gap``. The first
frame primes every stream, so frames ``1 .. gap - 1`` are compared with frame
0 (a shorter baseline while the stream starts) and every later frame ``t``
with frame ``t - gap``. Each frame still costs one search.
"""

from __future__ import annotations

from collections import deque
from typing import Callable

from .fallback import GuardedStream

__all__ = ["GappedStreams"]


class GappedStreams:
    """``gap`` streams behind the one-stream interface the detector uses (``run``, ``memory``, ``close``).

    Parameters
    ----------
    open_stream : callable
        Opens one :class:`~bbme.backends.fallback.GuardedStream`; called ``gap`` times.
    gap : int
        Frames between the two frames compared, >= 1.
    """

    def __init__(self, open_stream: Callable[[], GuardedStream], gap: int):
        self.gap = gap
        self._streams: list[GuardedStream] = []
        try:
            for _ in range(gap):
                self._streams.append(open_stream())
        except BaseException:
            self.close()
            raise
        self._frame = 0  # index of the next frame in the detector's stream
        self._in_flight: deque[tuple[GuardedStream, ...]] = deque()  # per submitted frame, the streams it went to

    @property
    def backend(self):
        """The backend of the stream that ran last (they differ only after a device fallback)."""
        return self._streams[(self._frame - 2) % self.gap if self._frame > 1 else 0].backend

    @property
    def variant(self) -> str:
        return self._streams[(self._frame - 2) % self.gap if self._frame > 1 else 0].variant

    def _next(self) -> tuple[GuardedStream, ...]:
        """The streams the next frame goes to: every one for the first frame (which primes them), else one."""
        if self._frame == 0:
            return tuple(self._streams)
        return (self._streams[(self._frame - 1) % self.gap],)

    def run(self, frames, *, maps: bool = True):
        """Frame ``t`` against frame ``t - gap`` (against frame 0 while ``t < gap``); ``None`` for frame 0."""
        outputs = None
        for stream in self._next():
            stream.frames_run = self._frame  # a fault then names the detector's frame
            outputs = stream.run(frames, maps=maps)
        self._frame += 1
        return outputs

    def submit(self, frames, *, maps: bool = True) -> None:
        """As :meth:`run`, the result to be had from :meth:`collect`, in the order of submission."""
        streams = self._next()
        for stream in streams:
            stream.frames_run = self._frame
            stream.submit(frames, maps=maps)
        self._in_flight.append(streams)
        self._frame += 1

    def collect(self):
        """The result of the oldest frame submitted (``None`` for the first frame)."""
        if not self._in_flight:
            raise RuntimeError("collect() without a frame submitted and not yet collected")
        outputs = None
        for stream in self._in_flight.popleft():
            outputs = stream.collect()
        return outputs

    @property
    def pending(self) -> int:
        return len(self._in_flight)

    def input_buffer(self):
        """The input buffer of the stream that takes the next frame (see :meth:`Stream.input_buffer`)."""
        return self._next()[0].input_buffer()

    def memory(self) -> dict[str, int]:
        total = {"device": 0, "host": 0}
        for stream in self._streams:
            for key, value in stream.memory().items():
                total[key] = total.get(key, 0) + value
        return total

    def close(self) -> None:
        for stream in self._streams:
            stream.close()
        self._streams = []
