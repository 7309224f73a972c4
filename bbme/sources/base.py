"""The frame-source interface: frames of one size, each with a timestamp, that fail loudly.

Iterating a :class:`FrameSource` yields (H, W, 3) BGR uint8 frames;
:meth:`FrameSource.frames_with_time` yields the same frames paired with their
timestamps. Every problem (a file that cannot be opened, a video that ends
early, a camera that stops, a frame whose size differs from the first) raises
:class:`InputError` with one line saying so.
"""

from __future__ import annotations

from typing import Iterable, Iterator, NamedTuple

import cv2
import numpy as np

__all__ = ["InputError", "TruncatedInputError", "TimedFrame", "FrameSource", "IterableSource"]


class InputError(RuntimeError):
    """An input cannot be opened, cannot be decoded or stops delivering frames."""


class TruncatedInputError(InputError):
    """A video or image sequence ended before the frame count its header announced."""


class TimedFrame(NamedTuple):
    """One frame and when it was taken.

    Attributes
    ----------
    frame : (H, W, 3) uint8
        BGR, in OpenCV's channel order.
    stamp_ns : int or None
        The frame's time in nanoseconds on the source's clock (see
        :attr:`FrameSource.clock`); ``None`` where the source has none.
    """

    frame: np.ndarray
    stamp_ns: int | None


class FrameSource:
    """An iterable of (H, W, 3) BGR uint8 frames, all of one size, each with a timestamp.

    Iterating yields the frames; :meth:`frames_with_time` yields
    :class:`TimedFrame` pairs (iterate one or the other, once).

    Attributes
    ----------
    name : str
        How messages refer to the source.
    fps : float or None
        Frame rate the source declares, if any.
    frame_count : int or None
        Frames the source announces, if known (not for cameras).
    frames_read : int
        Frames delivered so far.
    clock : str
        What the timestamps measure: ``"index / fps"`` for files (frame i
        at i / fps seconds, ``None`` without a frame rate), ``"wall clock"``
        for cameras (Unix time when the frame was read), ``"message"`` for
        bags (the image header's stamp, else the time it was recorded).
    """

    name: str = "input"
    fps: float | None = None
    frame_count: int | None = None
    clock: str = "index / fps"

    def __init__(self) -> None:
        self.frames_read = 0
        self._shape: tuple[int, ...] | None = None

    def _frames(self) -> Iterator[np.ndarray]:
        raise NotImplementedError

    def _timed_frames(self) -> Iterator[tuple[np.ndarray, int | None]]:
        """Raw frames with their stamps; by default frame i is at i / fps."""
        for index, frame in enumerate(self._frames()):
            yield frame, None if not self.fps else int(round(index * 1e9 / self.fps))

    def frames_with_time(self) -> Iterator[TimedFrame]:
        """Yield every frame as a :class:`TimedFrame` (BGR, one size)."""
        for frame, stamp_ns in self._timed_frames():
            if frame.ndim == 2:
                frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            elif frame.shape[2] == 4:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
            if self._shape is None:
                self._shape = frame.shape
            elif frame.shape != self._shape:
                raise InputError(
                    f"{self.name}: frame {self.frames_read} is {frame.shape[1]}x{frame.shape[0]}, "
                    f"but the first was {self._shape[1]}x{self._shape[0]}; all frames must have one size"
                )
            self.frames_read += 1
            yield TimedFrame(frame, stamp_ns)

    def __iter__(self) -> Iterator[np.ndarray]:
        for frame, _ in self.frames_with_time():
            yield frame

    def close(self) -> None:
        """Release the device or file."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class IterableSource(FrameSource):
    """Frames from any iterable of arrays (a generated clip, a list); timestamped by index / fps."""

    def __init__(self, frames: Iterable[np.ndarray], *, name: str = "frames", fps: float | None = None,
                 frame_count: int | None = None):
        super().__init__()
        self._iterable = frames
        self.name = name
        self.fps = fps
        if frame_count is None and hasattr(frames, "__len__"):
            frame_count = len(frames)
        self.frame_count = frame_count

    def _frames(self):
        for i, frame in enumerate(self._iterable):
            if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim not in (2, 3) \
                    or (frame.ndim == 3 and frame.shape[2] not in (3, 4)):
                raise InputError(f"{self.name}: frame {i} is not an (H, W) or (H, W, 3) uint8 image")
            yield frame
