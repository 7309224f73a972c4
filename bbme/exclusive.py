"""One user at a time: a detector is one stream of frames, so it refuses to be used by two threads at once.

Frames from two threads would interleave in no defined order, and each
result compares a frame with whichever frame came before it: there is no
correct answer to give. So a detector used by a second thread while the
first is inside ``process()`` (or ``reset()``) raises
:class:`ConcurrentUseError` at once, before any work, and the first call
goes on undisturbed. Handing a detector from one thread to another between
calls is fine; several threads each with a detector of their own run in
parallel (see docs/RELIABILITY.md).
"""

from __future__ import annotations

import threading

__all__ = ["ConcurrentUseError", "ExclusiveUse"]


class ConcurrentUseError(RuntimeError):
    """A detector was called from a second thread while another call on it was running."""


class ExclusiveUse:
    """A non-blocking guard: ``with guard:`` enters, or raises :class:`ConcurrentUseError` if taken.

    Parameters
    ----------
    what : str
        How the error names the guarded object (``"this Detector"``).
    """

    def __init__(self, what: str):
        self.what = what
        self._lock = threading.Lock()
        self._holder: str | None = None

    def __enter__(self):
        if not self._lock.acquire(blocking=False):
            raise ConcurrentUseError(
                f"{self.what} is in use by thread {self._holder!r}; a detector is one stream of frames and "
                f"takes one call at a time: give each thread a detector of its own"
            )
        self._holder = threading.current_thread().name
        return self

    def __exit__(self, *exc) -> None:
        self._holder = None
        self._lock.release()
