"""A camera by its OpenCV index; its frames are stamped with the wall clock when read."""

from __future__ import annotations

import time

import cv2
import numpy as np

from .base import FrameSource, InputError

__all__ = ["CameraSource"]


class CameraSource(FrameSource):
    """A camera by its OpenCV index; a camera never ends, so any failed read is an error.

    Timestamps are the wall clock (Unix time, ns) when each frame was read.
    """

    clock = "wall clock"

    def __init__(self, index: int):
        super().__init__()
        self.index = int(index)
        self.name = f"camera {self.index}"
        self._capture = cv2.VideoCapture(self.index)
        if not self._capture.isOpened():
            self._capture.release()
            raise InputError(f"cannot open camera {self.index}: no such device, or it is busy or not permitted")
        fps = self._capture.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if np.isfinite(fps) and 0 < fps <= 1000 else None

    def _frames(self):
        while True:
            ok, frame = self._capture.read()
            if not ok or frame is None:
                if self.frames_read == 0:
                    raise InputError(f"camera {self.index} opened but delivered no frame")
                raise InputError(f"camera {self.index} stopped delivering frames after {self.frames_read} frames")
            yield frame

    def _timed_frames(self):
        # Stamped as soon as the read returns: the nearest this side of the driver to when it was taken.
        for frame in self._frames():
            yield frame, time.time_ns()

    def close(self) -> None:
        self._capture.release()
