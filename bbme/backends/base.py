"""The interface every backend implements.

A *backend* is one device that runs the pipeline (``warp:cuda:0``,
``opencl:0:0``...). It opens *streams*: the device-resident state of one or
more video streams of a fixed geometry (buffers, compiled kernels, the
previous frame). A stream runs the per-frame pipeline as separate steps so
that each can be timed alone::

    upload -> preprocess -> match -> reduce -> download -> advance

Steps may be asynchronous on the device; ``download`` and ``synchronize``
wait for them. :meth:`Stream.submit` and :meth:`Stream.collect` split a frame
into what is queued and what is waited for, so that a stream can take the
next frame while the device works on the last (``Detector.submit``); a
stream that cannot overlap them computes at ``submit``.

Frames reach a stream as host arrays, or as :class:`bbme.frames.Frames`
(:meth:`Stream.upload_frames`) once the backend has accepted them
(:meth:`Backend.accept_frames`): device frames where the backend reads them
in place.

A backend family (``warp``, ``opencl``) has *variants*: stream classes that
differ in their kernels, each listed in the family's ``VARIANTS`` table by
name, so adding a variant is one file and one line.
"""

from __future__ import annotations

import importlib
from abc import ABC, abstractmethod
from collections import deque
from typing import Callable, ClassVar, Mapping

import numpy as np

from ..frames import Frames, frames_to_host
from ..params import Geometry
from ..result import StepOutputs

__all__ = ["Backend", "Stream", "BackendUnavailableError", "load_object"]


class BackendUnavailableError(RuntimeError):
    """A backend's package or device is missing; the message says what to install or check."""


def load_object(path: str):
    """Import ``"package.module:Name"`` and return ``Name``."""
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


class Stream(ABC):
    """Device state for ``batch`` streams of frames of one geometry.

    Subclasses implement the steps; :meth:`run` strings them together.

    Parameters
    ----------
    backend : Backend
    geometry : Geometry
    batch : int
        Number of independent streams processed per launch. Frames are passed
        as one array of shape (batch, H, W) or (batch, H, W, 3).
    confidence : bool
        Also compute each block's match-confidence outputs (``docs/ALGORITHM.md``
        steps 4b and 4c: the runner-up SAD and the texture). A confidence
        stream's :meth:`download` always returns ``motion``, ``cost``,
        ``second`` and ``texture``, which the host stages need; ``mask`` and
        ``motion_image`` only with ``maps``.
    """

    #: Variant name, set by :meth:`Backend.open_stream` from the family's ``VARIANTS`` table.
    variant: str = ""

    def __init__(self, backend: "Backend", geometry: Geometry, batch: int = 1, *, confidence: bool = False):
        self.backend = backend
        self.geometry = geometry
        self.batch = batch
        self.confidence = bool(confidence)
        self.primed = False  # True once a previous frame is on the device
        self._pending: deque = deque()  # what submit() queued and collect() has not returned

    # -- steps -------------------------------------------------------------
    @abstractmethod
    def upload(self, frames: np.ndarray) -> None:
        """Copy ``frames`` (batch, H, W[, 3]) uint8 to the device."""

    @abstractmethod
    def preprocess(self) -> None:
        """Steps 1-2: grey and downscale the uploaded frames into the current buffer."""

    @abstractmethod
    def match(self) -> None:
        """Step 4: block search of the current frame in the previous one (and 4b-4c for a confidence stream)."""

    @abstractmethod
    def reduce(self) -> None:
        """Steps 5-8: magnitude, histogram, threshold, mask, projection, column extents."""

    @abstractmethod
    def download(self, maps: bool) -> list[StepOutputs]:
        """Wait for the device and return one :class:`StepOutputs` per stream.

        The grid-shaped maps come back only when ``maps`` is true.
        """

    @abstractmethod
    def advance(self) -> None:
        """Make the current processed frame the previous one (no copy where avoidable)."""

    def upload_frames(self, frames: Frames) -> None:
        """Upload classified frames (batch-leading, see :meth:`Frames.batched`).

        This default uploads host values with :meth:`upload`, and frames
        elsewhere through a copy to the host: a stream meets those only as
        the CPU stream of a fallback, since detectors refuse device frames
        up front for backends that cannot read them.
        """
        self.upload(frames.host if frames.location == "host" else frames_to_host(frames))

    def input_buffer(self) -> np.ndarray | None:
        """A host array (batch, H, W[, 3]) uint8 that the next :meth:`upload` reads without a host copy
        (pinned staging), where the stream has one; it is free to be written when returned."""
        return None

    def synchronize(self) -> None:
        """Wait for all queued device work."""

    #: True where :meth:`preload` keeps the frames in device memory, so that
    #: :meth:`use_preloaded` moves no frame across the bus.
    resident_preload: ClassVar[bool] = False

    def preload(self, frame_sets: np.ndarray) -> None:
        """Keep ``frame_sets`` (K, batch, H, W[, 3]) uint8 ready as inputs.

        For measuring frames that are already resident on the device (as from
        a camera or decoder writing to device memory). This default keeps them
        on the host and :meth:`use_preloaded` uploads them.
        """
        self._preloaded = [np.ascontiguousarray(f) for f in frame_sets]

    def use_preloaded(self, k: int) -> None:
        """Make preloaded frame set ``k`` the input of the next :meth:`preprocess` (instead of :meth:`upload`)."""
        self.upload(self._preloaded[k])

    def memory(self) -> dict[str, int]:
        """Bytes held for this stream: ``{"device": ..., "host": ...}``."""
        return {"device": 0, "host": 0}

    def search_work(self) -> str:
        """What the block search computes, in words, for tables that set engines side by side."""
        g = self.geometry
        return f"block SAD, {2 * min(g.search_range, g.proc_width - g.block_size) + 1} offsets a block"

    def close(self) -> None:
        """Release device resources early (they are also released when collected)."""

    # -- the pipeline ------------------------------------------------------
    def run(self, frames: np.ndarray | Frames, *, maps: bool = True) -> list[StepOutputs] | None:
        """Process one frame per stream; ``None`` for the very first (no previous frame).

        ``frames`` is a (batch, H, W[, 3]) uint8 array, or :class:`~bbme.frames.Frames`.
        """
        if isinstance(frames, Frames):
            self.upload_frames(frames)
        else:
            self.upload(frames)
        self.preprocess()
        if not self.primed:
            self.advance()
            self.synchronize()
            self.primed = True
            return None
        self.match()
        self.reduce()
        outputs = self.download(maps)
        self.advance()
        return outputs

    #: Frames that may be submitted and not yet collected: streams that overlap frames
    #: double-buffer their transfers, so the detectors keep at most this many in flight.
    MAX_PENDING: ClassVar[int] = 2

    def submit(self, frames: np.ndarray | Frames, *, maps: bool = True) -> None:
        """Queue one frame per stream; :meth:`collect` returns its outputs, frames in order.

        This default computes them now (:meth:`run`); streams that overlap a
        frame's transfers with the previous frame's work override both.
        """
        self._pending.append(self.run(frames, maps=maps))

    def _queue_search(self, start_download: Callable[[], object]) -> None:
        """For a submitting stream, after a frame's preprocessing: on the first frame only keep it as
        the previous one; on later frames search and reduce, then queue what ``start_download()``
        returns (what the stream's :meth:`collect` waits on); ``None`` is queued for the first frame."""
        if not self.primed:
            self.advance()
            self.primed = True
            self._pending.append(None)
            return
        self.match()
        self.reduce()
        ticket = start_download()
        self.advance()
        self._pending.append(ticket)

    def collect(self) -> list[StepOutputs] | None:
        """The outputs of the oldest frame submitted and not yet collected (``None`` for the very first),
        waiting for the device."""
        if not self._pending:
            raise RuntimeError("collect() without a frame submitted and not yet collected")
        return self._pending.popleft()

    @property
    def pending(self) -> int:
        """Frames submitted and not yet collected."""
        return len(self._pending)

    def reset(self) -> None:
        """Forget the previous frame: the next frame starts a new stream."""
        self.primed = False
        self._pending.clear()


class Backend(ABC):
    """One device of one backend family.

    Subclasses set ``family``, ``VARIANTS`` and implement :meth:`probe` and
    :meth:`open`. Instances are made through :func:`bbme.backends.get_backend`.
    """

    family: ClassVar[str] = ""
    #: variant name -> "module:StreamClass", imported only when used.
    VARIANTS: ClassVar[Mapping[str, str]] = {}
    #: False for comparison engines that are not bit-exact with the reference.
    exact: ClassVar[bool] = True
    #: True for engines the kernels are measured against (the paper's StereoBM, the same search
    #: in OpenCV primitives, dense optical flow): ``auto`` and the CPU fallback never choose them,
    #: and the benchmark's kernel targets do not count them, exact or not.
    comparison: ClassVar[bool] = False

    def __init__(self, name: str, *, kind: str, description: str):
        self.name = name
        self.kind = kind  # "cpu" or "gpu"
        self.description = description

    def accept_frames(self, frames: Frames, name: str, *, batch: int | None = None) -> Frames:
        """``frames`` as this backend reads them, or ``TypeError``/``ValueError`` before any device work.

        ``batch`` is the number of streams of a batch (``None``: one frame),
        for checks that need the frames' shape. This default reads host
        memory only; families that read device arrays in place override it.
        """
        if frames.location != "host":
            raise TypeError(self.refusal(frames, name, "reads frames from host memory only"))
        return frames

    def refusal(self, frames: Frames, name: str, why: str) -> str:
        """The message refusing ``frames``: what the backend reads, and what it got."""
        return (f"backend {self.name!r} {why}; {name} is {frames.describe()}: copy it to the host "
                f"first, or use a backend on its device (bbme.backends())")

    @classmethod
    @abstractmethod
    def probe(cls) -> tuple[list[str], dict[str, str]]:
        """What this family can run here.

        Returns ``(names, unavailable)``: usable backend names, fastest first,
        and for each name (or pattern) that cannot run here, the reason.
        """

    @classmethod
    @abstractmethod
    def open(cls, name: str) -> "Backend":
        """The backend called ``name``; raises :class:`BackendUnavailableError` if it cannot run here."""

    @property
    def default_variant(self) -> str:
        """The variant used when none is named: the fastest on this kind of device."""
        return next(iter(self.VARIANTS))

    def variants(self) -> list[str]:
        return list(self.VARIANTS)

    def resolve_variant(self, variant: str | None) -> str:
        """Validate a variant name (``None`` means the default) and return it."""
        variant = self.default_variant if variant is None else variant
        if not isinstance(variant, str):
            raise TypeError(f"variant must be a string, got {type(variant).__name__} {variant!r}")
        if variant not in self.VARIANTS:
            raise ValueError(
                f"variant must be one of {sorted(self.VARIANTS)} for backend {self.name!r}, got {variant!r}"
            )
        return variant

    def open_stream(self, geometry: Geometry, *, variant: str | None = None, batch: int = 1,
                    confidence: bool = False) -> Stream:
        """Allocate buffers and compile (or fetch from cache) the variant's kernels.

        ``confidence`` asks for the match-confidence outputs too (see :class:`Stream`).
        """
        variant = self.resolve_variant(variant)
        stream = load_object(self.VARIANTS[variant])(self, geometry, batch, confidence=confidence)
        stream.variant = variant
        return stream

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name}: {self.description}>"
