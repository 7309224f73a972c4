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

    @property
    def backend(self):
        """The backend of the stream that ran last (they differ only after a device fallback)."""
        return self._streams[(self._frame - 2) % self.gap if self._frame > 1 else 0].backend

    @property
    def variant(self) -> str:
        return self._streams[(self._frame - 2) % self.gap if self._frame > 1 else 0].variant

    def run(self, frames, *, maps: bool = True):
        """Frame ``t`` against frame ``t - gap`` (against frame 0 while ``t < gap``); ``None`` for frame 0."""
        if self._frame == 0:
            for stream in self._streams:
                stream.frames_run = 0
                stream.run(frames, maps=maps)  # primes: returns None
            self._frame = 1
            return None
        stream = self._streams[(self._frame - 1) % self.gap]
        stream.frames_run = self._frame  # a fault then names the detector's frame
        outputs = stream.run(frames, maps=maps)
        self._frame += 1
        return outputs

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
