"""The public detector: a stream of frames in, obstacles out."""

from __future__ import annotations

import math
import numbers

import numpy as np

from .backends import resolve, warn_fallback
from .backends.fallback import check_fallback, open_guarded_stream
from .backends.gapped import GappedStreams
from .exclusive import ExclusiveUse
from .frames import Frames, as_frames
from .params import Geometry, Params, check_grey, check_int
from .presets import DEFAULT_PRESET, resolve_preset
from .result import Result, StepOutputs
from .stages.frame import HostStages
from .steering import check_steering_options

__all__ = ["Detector", "BatchDetector", "block_match"]


class _StreamingBase:
    """Shared by :class:`Detector` and :class:`BatchDetector`: backend choice and result assembly."""

    def __init__(self, *, preset, block_size, search_range, scale, min_column_blocks, backend, variant, maps,
                 batch, fps, path_width, margin, fallback):
        self.preset = resolve_preset(preset)
        self.params = Params(block_size=block_size, search_range=search_range, scale=scale,
                             min_column_blocks=min_column_blocks)
        if not isinstance(maps, (bool, np.bool_)):
            raise TypeError(f"maps must be a bool, got {type(maps).__name__} {maps!r}")
        self.maps = bool(maps)
        if fps is not None and (isinstance(fps, bool) or not isinstance(fps, numbers.Real)
                                or not math.isfinite(fps) or fps <= 0):
            raise ValueError(f"fps must be None or a positive number, got {fps!r}")
        self.fps = None if fps is None else float(fps)
        self.path_width, self.margin = check_steering_options(path_width=path_width, margin=margin)
        self._stages: HostStages | None = None
        self.fallback = check_fallback(fallback)
        self._batch = batch
        self._in_use = ExclusiveUse(f"this {type(self).__name__}")
        self._backend, note = resolve(backend)
        self._variant = self._backend.resolve_variant(variant)
        warn_fallback(note, stacklevel=4)
        self._frames_backend = self._backend  # the backend that says which frames it reads (not a fallback's)
        self._stream = None
        self._geometry: Geometry | None = None
        self._index = 0  # frames given (processed or submitted)
        self._collected = 0  # frames whose results came back

    @property
    def backend(self) -> str:
        """Name of the backend that computes the results."""
        return self._backend.name

    @property
    def variant(self) -> str:
        return self._variant

    @property
    def geometry(self) -> Geometry | None:
        """Geometry of the stream, fixed by its first frame (``None`` before it)."""
        return self._geometry

    @property
    def frame_index(self) -> int:
        """Index the next frame will get."""
        return self._index

    @property
    def frame_gap(self) -> int:
        """Frames between the two frames each result compares (the preset's ``baseline_s`` at ``fps``)."""
        return self.preset.frame_gap(self.fps)

    def memory(self) -> dict[str, int]:
        """Bytes held per the whole stream state: ``{"device": ..., "host": ...}``."""
        return self._stream.memory() if self._stream is not None else {"device": 0, "host": 0}

    @property
    def pending(self) -> int:
        """Frames submitted (:meth:`submit`) whose results :meth:`collect` has not yet returned."""
        return self._index - self._collected

    #: At most this many frames may be submitted and not yet collected.
    max_pending = 2

    def reset(self) -> None:
        """Start a new stream: forget the previous frame, the frame size and the tracks.

        Frames submitted and not yet collected are discarded with the stream.
        """
        with self._in_use:
            if self._stream is not None:
                self._stream.close()
            self._stream = None
            self._stages = None
            self._geometry = None
            self._index = 0
            self._collected = 0

    def _frame_buffer(self) -> np.ndarray:
        """(batch, H, W[, 3]): the stream's input buffer (see :meth:`Detector.frame_buffer`), or a new host array."""
        with self._in_use:
            if self._stream is None:
                raise RuntimeError("frame_buffer() needs the stream's frame shape: give the first frame to "
                                   "process() or submit() first")
            buffer = self._stream.input_buffer()
        if buffer is None:
            buffer = np.empty((self._batch, *self._geometry.frame_shape), np.uint8)
        return buffer

    def pipelined(self, frames):
        """Process an iterable of frames with one frame in flight: yields ``process``'s result of each, in order
        (a list per step for :class:`BatchDetector`).

        Each result comes once the next frame has been submitted (or the
        frames have ended), so the host's work on one frame's result overlaps
        the device's work on the next frame.
        """
        for frame in frames:
            self.submit(frame)
            if self.pending >= self.max_pending:
                yield self.collect()
        while self.pending:
            yield self.collect()

    def _accept(self, value, name: str, batch: int | None):
        """``value`` checked and in the form streams take (a host array, or Frames), with its geometry.

        Every check runs before any device work: kind and dtype
        (:func:`bbme.frames.as_frames`), whether the backend reads it where it
        is, and the stream's shape.
        """
        frames = self._frames_backend.accept_frames(as_frames(value, name=name, batch=batch), name, batch=batch)
        frame_shape = frames.shape if batch is None else frames.shape[1:]
        geometry = self._check_shape(frame_shape, name if batch is None else f"{name}[i]")
        # Host values take the streams' array path; device frames go as Frames, batch-leading either way.
        if frames.location == "host":
            return (frames.host if batch is not None else frames.host[None]), geometry
        return (frames if batch is not None else frames.batched()), geometry

    def _check_shape(self, shape: tuple[int, ...], name: str) -> Geometry:
        if self._geometry is None:
            return self.params.geometry(shape, vertical_range=self.preset.vertical_range)
        if tuple(shape) != self._geometry.frame_shape:
            raise ValueError(
                f"{name} must keep the stream's shape {self._geometry.frame_shape}, got {tuple(shape)}; "
                f"call reset() to start a stream of another size"
            )
        return self._geometry

    def _open(self, geometry: Geometry) -> None:
        if self._stream is None:
            self._stream = GappedStreams(
                lambda: open_guarded_stream(self._backend, geometry, variant=self._variant, batch=self._batch,
                                            fallback=self.fallback, confidence=self.preset.confidence),
                self.frame_gap)
            self._stages = HostStages(self.preset, self.params, geometry, streams=self._batch, fps=self.fps,
                                      path_width=self.path_width, margin=self.margin)
            self._geometry = geometry

    def _run(self, frames: np.ndarray | Frames, geometry: Geometry) -> list[StepOutputs] | None:
        with self._in_use:
            if self.pending:
                raise RuntimeError(f"process() with {self.pending} frame(s) submitted and not yet collected: "
                                   f"collect() them first")
            self._open(geometry)
            try:
                outputs = self._stream.run(frames, maps=self.maps)
            finally:  # after a fallback, the CPU backend computes (and names) the results
                self._backend, self._variant = self._stream.backend, self._stream.variant
            self._index += 1
            self._collected += 1
            return outputs

    def _submit(self, frames: np.ndarray | Frames, geometry: Geometry) -> None:
        with self._in_use:
            if self.pending >= self.max_pending:
                raise RuntimeError(f"submit() with {self.pending} frames submitted and not yet collected (at most "
                                   f"{self.max_pending}): collect() one first")
            self._open(geometry)
            try:
                self._stream.submit(frames, maps=self.maps)
            finally:
                self._backend, self._variant = self._stream.backend, self._stream.variant
            self._index += 1

    def _collect(self) -> tuple[list[StepOutputs] | None, int]:
        with self._in_use:
            if not self.pending:
                raise RuntimeError("collect() without a frame submitted and not yet collected: submit() one first")
            try:
                outputs = self._stream.collect()
            finally:
                self._backend, self._variant = self._stream.backend, self._stream.variant
            self._collected += 1
            return outputs, self._collected - 1

    def _result(self, out: StepOutputs, stream: int, frame_index: int) -> Result:
        found = self._stages(out, stream)
        maps = self.maps
        return Result(
            frame_index=frame_index, histogram=out.histogram, threshold=int(out.threshold),
            projection=found.projection, obstacles=found.obstacles, backend=self.backend, variant=self.variant,
            frame_shape=self._geometry.frame_shape, motion=out.motion if maps else None,
            cost=out.cost if maps else None, mask=found.mask if maps else None,
            motion_image=out.motion_image, column_top=found.column_top, column_bottom=found.column_bottom,
            steering=found.steering, detections=found.detections, tracks=found.tracks or [],
            valid=found.valid if maps else None, second=out.second if maps else None,
            texture=out.texture if maps else None,
            vertical_texture=out.vertical_texture if maps else None, background=found.background,
            frame_gap=min(self.frame_gap, frame_index),
        )


class Detector(_StreamingBase):
    """Detect approaching moving obstacles in a stream of camera frames.

    Parameters
    ----------
    preset : str or Preset, keyword-only
        Which stages run (see :data:`bbme.PRESETS`): ``"default"`` (match
        confidence, ego-motion, tracking, steering with hysteresis) or
        ``"paper"``, Kim & Do's rule exactly.
    block_size : int, keyword-only
        Block side S in processed pixels (default 8).
    search_range : int, keyword-only
        R, the horizontal search range -R..R (default 16).
    scale : int, keyword-only
        Integer downscale factor before matching; 0 (the default) chooses it
        from the frame's width: the largest that keeps at least 320 pixels
        across (2 for 640x480, the paper's setting; 1 below 640 pixels wide).
    min_column_blocks : int, keyword-only
        Masked blocks a block column needs to count as obstacle (default 3).
    backend : str, keyword-only
        A name from :func:`bbme.backends` or ``"auto"`` (default): the fastest
        available, with a warning when that means the CPU.
    variant : str or None, keyword-only
        Kernel variant (see :func:`bbme.variants`); ``None`` picks the
        backend's fastest.
    maps : bool, keyword-only
        Return the grid-shaped maps (motion, cost, mask, motion image, and
        the confidence maps where the preset has them) with each result
        (default True). With False they are left out of the results; only
        the small results cross from the device where the preset needs no
        map on the host.
    fps : float or None, keyword-only
        Frame rate of the stream, for times to contact in seconds (default
        None: in frames only).
    path_width, margin : float, keyword-only
        Steering settings of :func:`bbme.steer` (defaults 0.3 and 0).
    fallback : None or "cpu", keyword-only
        What a device fault mid-stream does (see
        :mod:`bbme.backends.fallback`): ``None`` (default) raises
        :class:`~bbme.backends.fallback.DeviceFaultError` naming the backend
        and the frame; ``"cpu"`` continues on a CPU backend from the previous
        frame, with one warning, and stays there.

    A detector takes one call at a time: used from a second thread while a
    call runs, it raises :class:`~bbme.exclusive.ConcurrentUseError`.

    Examples
    --------
    >>> det = bbme.Detector(backend="numpy")
    >>> for frame in frames:              # (H, W, 3) BGR uint8
    ...     result = det.process(frame)   # None for the first frame
    >>> for result in det.pipelined(frames):  # one frame in flight: submit() and collect()
    ...     pass

    Frames may be NumPy arrays, DLPack host arrays, or device arrays the
    backend reads in place (docs/FRAMES.md).
    """

    def __init__(self, *, preset=DEFAULT_PRESET, block_size: int = 8, search_range: int = 16, scale: int = 0,
                 min_column_blocks: int = 3, backend: str = "auto", variant: str | None = None,
                 maps: bool = True, fps: float | None = None, path_width: float = 0.3, margin: float = 0.0,
                 fallback: str | None = None):
        super().__init__(preset=preset, block_size=block_size, search_range=search_range, scale=scale,
                         min_column_blocks=min_column_blocks, backend=backend, variant=variant,
                         maps=maps, batch=1, fps=fps, path_width=path_width, margin=margin,
                         fallback=fallback)

    def process(self, frame) -> Result | None:
        """Process the next frame.

        Parameters
        ----------
        frame : (H, W) or (H, W, 3) uint8
            Grey, or BGR in OpenCV's channel order. Every frame of a stream
            has the shape of the first. A NumPy array, a host array that
            speaks DLPack (a PyTorch CPU tensor, a Warp CPU array), or a
            device array the backend reads in place: a CUDA array on a Warp
            CUDA backend, a ``pyopencl.array.Array`` of the backend's context
            on an OpenCL backend (see :mod:`bbme.frames` and docs/FRAMES.md).

        Returns
        -------
        Result or None
            ``None`` for the first frame of the stream, which has nothing to
            be compared with. A rejected frame raises before any device work
            and leaves the stream as it was.
        """
        frames, geometry = self._accept(frame, "frame", None)
        outputs = self._run(frames, geometry)
        return None if outputs is None else self._result(outputs[0], 0, self._collected - 1)

    def submit(self, frame) -> None:
        """Queue the next frame and return; :meth:`collect` returns its result later.

        On a GPU backend the frame's upload and kernels are queued and the
        call returns without waiting for them, so the next frame's upload
        overlaps this frame's kernels; elsewhere the frame is processed now.
        Results are those :meth:`process` gives, frame for frame. At most
        :attr:`max_pending` frames may wait to be collected. The caller may
        write into the frame's array again once ``submit`` returns (host
        values are copied into staging; device frames are ordered as
        docs/FRAMES.md says).

        Parameters
        ----------
        frame : as for :meth:`process`

        Raises
        ------
        RuntimeError
            When :attr:`max_pending` frames are already waiting.
        """
        frames, geometry = self._accept(frame, "frame", None)
        self._submit(frames, geometry)

    def frame_buffer(self) -> np.ndarray:
        """A host array (H, W[, 3]) uint8 to write the next frame into, then give to :meth:`process` or :meth:`submit`.

        On a Warp CUDA backend it is the pinned staging buffer that frame is
        uploaded from, so the frame is not copied on the host (a camera or
        decoder can read into it: ``capture.read(image=buffer)``); each call
        waits until the buffer it returns is free, so call it for every
        frame. Elsewhere it is a new host array. The first frame sets the
        shape, so it must have been given.

        Raises
        ------
        RuntimeError
            Before the stream's first frame.
        """
        return self._frame_buffer()[0]

    def collect(self) -> Result | None:
        """The result of the oldest frame submitted and not yet collected (``None`` for a stream's first frame).

        Waits for the device. Raises ``RuntimeError`` when nothing is waiting.
        """
        outputs, index = self._collect()
        return None if outputs is None else self._result(outputs[0], 0, index)

class BatchDetector(_StreamingBase):
    """Detect obstacles in ``streams`` independent video streams at once.

    Each call to :meth:`process` takes one frame of every stream, as one
    array, and processes all of them in the same kernel launches. Parameters
    are those of :class:`Detector`, plus ``streams``.
    """

    def __init__(self, *, streams: int, preset=DEFAULT_PRESET, block_size: int = 8, search_range: int = 16,
                 scale: int = 0, min_column_blocks: int = 3, backend: str = "auto", variant: str | None = None,
                 maps: bool = True, fps: float | None = None, path_width: float = 0.3, margin: float = 0.0,
                 fallback: str | None = None):
        streams = check_int("streams", streams, minimum=1)
        super().__init__(preset=preset, block_size=block_size, search_range=search_range, scale=scale,
                         min_column_blocks=min_column_blocks, backend=backend, variant=variant,
                         maps=maps, batch=streams, fps=fps, path_width=path_width, margin=margin,
                         fallback=fallback)

    @property
    def streams(self) -> int:
        return self._batch

    def process(self, frames) -> list[Result] | None:
        """Process one frame per stream.

        Parameters
        ----------
        frames : (streams, H, W) or (streams, H, W, 3) uint8
            Any kind of array :meth:`Detector.process` takes.

        Returns
        -------
        list of Result (one per stream), or None for the first frames.
        """
        frames, geometry = self._accept(frames, "frames", self._batch)
        outputs = self._run(frames, geometry)
        return None if outputs is None else self._results(outputs, self._collected - 1)

    def submit(self, frames) -> None:
        """Queue one frame per stream (see :meth:`Detector.submit`)."""
        frames, geometry = self._accept(frames, "frames", self._batch)
        self._submit(frames, geometry)

    def frame_buffer(self) -> np.ndarray:
        """A host array (streams, H, W[, 3]) uint8 for the next frames (see :meth:`Detector.frame_buffer`)."""
        return self._frame_buffer()

    def collect(self) -> list[Result] | None:
        """The results of the oldest frames submitted and not yet collected (see :meth:`Detector.collect`)."""
        outputs, index = self._collect()
        return None if outputs is None else self._results(outputs, index)

    def _results(self, outputs: list[StepOutputs], index: int) -> list[Result]:
        return [self._result(o, i, index) for i, o in enumerate(outputs)]


def block_match(prev: np.ndarray, cur: np.ndarray, *, block_size: int, search_range: int,
                backend: str = "numpy", variant: str | None = None):
    """Horizontal exhaustive block matching of two grey frames.

    Parameters
    ----------
    prev, cur : (H, W) uint8
        The previous and the current frame, of the same shape.
    block_size : int
        Block side S.
    search_range : int
        Offsets -R..R are searched.
    backend, variant : str
        Where to compute (default the NumPy reference).

    Returns
    -------
    motion : (H // S, W // S) int32
        Per block, how far its content moved from ``prev`` to ``cur``,
        positive to the right.
    cost : (H // S, W // S) int32
        The SAD of the chosen candidate.
    """
    prev = check_grey(prev, "prev")
    cur = check_grey(cur, "cur")
    if prev.shape != cur.shape:
        raise ValueError(f"cur must have the shape of prev {prev.shape}, got {cur.shape}")
    params = Params(block_size=block_size, search_range=search_range, scale=1)
    geometry = params.geometry(cur.shape)
    chosen, note = resolve(backend)
    warn_fallback(note)
    stream = chosen.open_stream(geometry, variant=variant, batch=1)
    try:
        stream.run(prev[None])
        stream.upload(cur[None])
        stream.preprocess()
        stream.match()
        stream.reduce()
        out = stream.download(maps=True)[0]
    finally:
        stream.close()
    return out.motion, out.cost
