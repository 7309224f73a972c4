"""Device faults: a clear error naming the backend and the frame, or, when asked, a CPU backend takes over.

A stream's steps run on a device that can fail mid-stream: a kernel launch or
a copy raises, the context is lost. The detectors open their streams through
:func:`open_guarded_stream`, which wraps the backend's stream in a
:class:`GuardedStream`:

* by default a failure raises :class:`DeviceFaultError`, naming the backend,
  the variant, the frame and the device's own error. The stream is then
  unusable: every later frame raises the same error until ``reset()``;
* with ``fallback="cpu"`` the failed stream is dropped and a stream on a CPU
  backend opened (:func:`cpu_backend_for`), primed with the previous frame,
  which the guard keeps on the host for this, and given the frame that
  failed. Processing goes on there, and one ``RuntimeWarning`` line says so.
  No frame is skipped or computed twice: the failed frame's results come
  from the CPU stream, computed once from the same two frames, and every
  backend it can choose is bit-exact with the reference.

``TypeError`` and ``ValueError`` are not device faults (they mean a bad
input, rejected before any device work) and pass through unchanged.

Frames submitted and not yet collected (:meth:`GuardedStream.submit`) are
kept on the host too, with a CPU fallback: a fault while they are in flight
reruns them on the CPU stream, in order, from the last frame collected, so
that each frame's results still come once.

Device frames (CUDA or pyopencl arrays) are copied to the host for this,
each frame, only where ``fallback="cpu"`` is asked for; after a fallback the
CPU stream reads every later device frame through a host copy.
"""

from __future__ import annotations

import warnings
from collections import deque

import numpy as np

from ..frames import Frames, frames_to_host
from . import AUTO_PREFERENCE, backends, get_backend
from .base import Backend, Stream

__all__ = ["FALLBACKS", "DeviceFaultError", "GuardedStream", "check_fallback", "cpu_backend_for",
           "open_guarded_stream"]

#: Accepted ``fallback=`` values: ``None`` (raise on a device fault) or ``"cpu"``.
FALLBACKS = (None, "cpu")

#: Errors that mean a bad argument, never a device fault.
_INPUT_ERRORS = (TypeError, ValueError)


class DeviceFaultError(RuntimeError):
    """A backend failed while processing a frame.

    Attributes
    ----------
    backend, variant : str
        Where it failed.
    frame : int
        Index of the frame being processed (as ``Result.frame_index`` counts).
    """

    def __init__(self, backend: str, variant: str, frame: int, cause: BaseException, *, when: str = "on",
                 note: str = ""):
        self.backend, self.variant, self.frame = backend, variant, frame
        super().__init__(f"backend {backend!r} (variant {variant!r}) failed {when} frame {frame}: "
                         f"{type(cause).__name__}: {cause}{note}")
        self.cause = cause


def check_fallback(fallback):
    """Validate a ``fallback=`` value and return it."""
    if fallback is not None and not isinstance(fallback, str):
        raise TypeError(f"fallback must be None or 'cpu', got {type(fallback).__name__} {fallback!r}")
    if fallback not in FALLBACKS:
        raise ValueError(f"fallback must be None or 'cpu', got {fallback!r}")
    return fallback


def cpu_backend_for(failed: Backend) -> list[Backend]:
    """CPU backends to continue on after ``failed``, best first.

    The bit-exact CPU backends usable here, in the order ``auto`` prefers them
    on a CPU, without ``failed``'s family when ``failed`` is itself a CPU
    backend (its fault may be the family's); the NumPy reference last, always.
    """
    chosen = []
    for family in AUTO_PREFERENCE["cpu"]:
        if failed.kind == "cpu" and family == failed.family:
            continue
        for name in backends():
            backend = get_backend(name)
            if backend.family == family and backend.kind == "cpu" and backend.exact \
                    and backend.name not in {b.name for b in chosen}:  # aliases name one device
                chosen.append(backend)
    chosen.append(get_backend("numpy"))
    return chosen


class GuardedStream:
    """A backend's :class:`~bbme.backends.base.Stream` whose device faults become clear errors or a CPU fallback.

    Offers what the detectors use of a stream: :meth:`run`, :meth:`memory`,
    :meth:`close`, and the ``backend`` and ``variant`` now computing.
    ``options`` go to every ``open_stream`` call, the fallback's included.
    """

    def __init__(self, backend: Backend, geometry, *, variant: str, batch: int, fallback: str | None, **options):
        self.backend = backend
        self.variant = variant
        self.geometry = geometry
        self.batch = batch
        self.fallback = check_fallback(fallback)
        self._options = options
        self.frames_run = 0  # frames given to the stream so far (the next frame's index)
        self.frames_collected = 0  # frames whose outputs came back (by run or collect)
        self._previous: np.ndarray | None = None  # the last frames run or collected, kept only for a fallback
        self._in_flight: deque[tuple[np.ndarray, bool]] = deque()  # submitted, not collected: (frames, maps)
        self._fault: DeviceFaultError | None = None
        self._stream: Stream | None = None
        try:
            self._stream = backend.open_stream(geometry, variant=variant, batch=batch, **options)
        except _INPUT_ERRORS:
            raise
        except Exception as exc:
            fault = DeviceFaultError(backend.name, variant, 0, exc, when="opening a stream for")
            if self.fallback is None:
                raise fault from exc
            self._take_over(fault)

    def _raise_if_stopped(self) -> None:
        if self._fault is not None:
            fault = self._fault
            raise DeviceFaultError(fault.backend, fault.variant, fault.frame, fault.cause,
                                   note="; the stream stopped there: call reset() to start a new one")

    def run(self, frames: np.ndarray | Frames, *, maps: bool = True):
        """:meth:`Stream.run`, with device faults handled as the module docstring says."""
        self._raise_if_stopped()
        try:
            outputs = self._stream.run(frames, maps=maps)
        except _INPUT_ERRORS:
            raise
        except Exception as exc:
            self._take_over(self._fault_of(exc, self.frames_run))
            outputs = self._stream.run(frames, maps=maps)
        if self.fallback is not None:
            self._previous = self._host_copy(frames, self._previous)
        self.frames_run += 1
        self.frames_collected += 1
        return outputs

    def submit(self, frames: np.ndarray | Frames, *, maps: bool = True) -> None:
        """:meth:`Stream.submit`, with device faults handled as the module docstring says."""
        self._raise_if_stopped()
        try:
            self._stream.submit(frames, maps=maps)
        except _INPUT_ERRORS:
            raise
        except Exception as exc:
            self._take_over(self._fault_of(exc, self.frames_run))
            self._stream.submit(frames, maps=maps)
        if self.fallback is not None:
            self._in_flight.append((self._host_copy(frames, None), maps))
        self.frames_run += 1

    def collect(self):
        """:meth:`Stream.collect`, with device faults handled as the module docstring says."""
        if not self.pending:
            raise RuntimeError("collect() without a frame submitted and not yet collected")
        self._raise_if_stopped()
        try:
            outputs = self._stream.collect()
        except _INPUT_ERRORS:
            raise
        except Exception as exc:
            self._take_over(self._fault_of(exc, self.frames_collected))
            outputs = self._stream.collect()
        if self.fallback is not None:
            self._previous = self._in_flight.popleft()[0]
        self.frames_collected += 1
        return outputs

    @property
    def pending(self) -> int:
        """Frames submitted and not yet collected."""
        return self.frames_run - self.frames_collected

    def input_buffer(self):
        """:meth:`Stream.input_buffer` of the stream now computing."""
        self._raise_if_stopped()
        return self._stream.input_buffer()

    def _fault_of(self, exc: Exception, frame: int) -> DeviceFaultError:
        """The fault of ``exc`` on ``frame``; raised at once (and kept) without a fallback."""
        fault = DeviceFaultError(self.backend.name, self.variant, frame, exc)
        if self.fallback is None:
            self._fault = fault
            raise fault from exc
        return fault

    @staticmethod
    def _host_copy(frames, into: np.ndarray | None) -> np.ndarray:
        # Copied: a camera or decoder may reuse the caller's buffer for the next frame.
        values = (frames.host if frames.location == "host" else frames_to_host(frames)) \
            if isinstance(frames, Frames) else frames
        if into is None or into.shape != values.shape:
            into = np.empty_like(values)
        np.copyto(into, values)
        return into

    def _take_over(self, fault: DeviceFaultError) -> None:
        """Drop the failed stream; continue on a CPU backend primed with the previous frame."""
        self._close_quietly()
        errors = []
        for backend in cpu_backend_for(self.backend):
            try:
                stream = backend.open_stream(self.geometry, variant=None, batch=self.batch, **self._options)
                if self._previous is not None:
                    stream.run(self._previous, maps=False)  # primes: returns None
                for frames, maps in self._in_flight:  # rerun what was in flight, in order
                    stream.submit(frames, maps=maps)
            except Exception as exc:  # try the next; the NumPy reference comes last
                errors.append(f"{backend.name}: {type(exc).__name__}: {exc}")
                continue
            self.backend, self.variant, self._stream = backend, stream.variant, stream
            since = self.frames_collected - 1 if self._previous is not None else self.frames_collected
            skipped = f" ({'; '.join(errors)})" if errors else ""
            warnings.warn(f"bbme: {fault}; continuing on {backend.name!r} (variant {stream.variant!r}) "
                          f"from frame {since}{skipped}", RuntimeWarning, stacklevel=5)
            return
        self._fault = fault  # nothing to continue on: later frames raise the fault again
        raise DeviceFaultError(fault.backend, fault.variant, fault.frame, fault.cause,
                               note=f"; no CPU backend could take over: {'; '.join(errors)}") from fault.cause

    def memory(self) -> dict[str, int]:
        return self._stream.memory() if self._stream is not None else {"device": 0, "host": 0}

    def _close_quietly(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            try:
                stream.close()
            except Exception:  # a failed device may fail again while releasing; nothing is left to save
                pass

    def close(self) -> None:
        if self._fault is not None:
            self._close_quietly()
        elif self._stream is not None:
            self._stream.close()
            self._stream = None


def open_guarded_stream(backend: Backend, geometry, *, variant: str, batch: int, fallback: str | None,
                        **options) -> GuardedStream:
    """Open ``backend``'s stream of ``variant`` for ``geometry`` inside a :class:`GuardedStream`.

    ``options`` are passed on to :meth:`Backend.open_stream`.
    """
    return GuardedStream(backend, geometry, variant=variant, batch=batch, fallback=fallback, **options)
