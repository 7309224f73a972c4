"""The newest frame's findings, shared between the detector and the live view's connections.

The detector only swaps a reference under a lock (:meth:`LatestFrame.publish`);
connections render and encode the images they need themselves, once per frame
and view, so a slow browser never holds the detector up: it just skips frames.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import cv2

from .. import render

__all__ = ["LatestFrame", "VIEWS"]

#: Image views a connection can stream.
VIEWS = ("annotated", "panels")
JPEG_QUALITY = 80


class LatestFrame:
    """Holds the newest frame, its result, steering and JSON record; counts versions."""

    def __init__(self, params):
        self.params = params
        self.version = 0
        self.closed = False
        self._condition = threading.Condition()
        self._latest = None
        self._times: deque[float] = deque(maxlen=30)
        self._jpegs: dict[tuple[int, str], bytes] = {}
        self._render_lock = threading.Lock()

    def publish(self, frame, result, steering, record: dict) -> None:
        """Make this frame the newest (a reference swap; never waits for a connection)."""
        now = time.monotonic()
        with self._condition:
            self._times.append(now)
            self._latest = (frame, result, steering, record)
            self.version += 1
            self._condition.notify_all()

    def close(self) -> None:
        """No more frames: wake every waiting connection so it can end."""
        with self._condition:
            self.closed = True
            self._condition.notify_all()

    def fps(self) -> float:
        """Frames published per second, over the last 30."""
        with self._condition:
            times = list(self._times)
        return (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0

    def wait_newer(self, version: int, timeout: float) -> int:
        """Wait until a frame newer than ``version`` is published or the run ends; the newest version."""
        with self._condition:
            self._condition.wait_for(lambda: self.version > version or self.closed, timeout=timeout)
            return self.version

    def state(self) -> dict:
        """The newest record with the live view's own fields: ``version``, ``fps``, ``done``."""
        with self._condition:
            latest, version, closed = self._latest, self.version, self.closed
        record = dict(latest[3]) if latest is not None else {}
        record.update(version=version, fps=round(self.fps(), 2), done=closed)
        return record

    def jpeg(self, view: str) -> tuple[int, bytes | None]:
        """The newest frame in ``view`` as JPEG bytes (rendered once per frame and view)."""
        with self._condition:
            latest, version = self._latest, self.version
        if latest is None:
            return version, None
        key = (version, view)
        with self._render_lock:
            cached = self._jpegs.get(key)
            if cached is None:
                frame, result, steering, _ = latest
                if view == "panels" and result.motion_image is not None:
                    image = render.panels(frame, result, self.params, steering)
                else:
                    image = render.annotate(frame, result, steering)
                ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
                cached = data.tobytes() if ok else b""
                self._jpegs = {k: v for k, v in self._jpegs.items() if k[0] == version}
                self._jpegs[key] = cached
        return version, cached
