"""What every OpenCL variant shares: the program cache, the buffers and every step but the search.

A variant is a subclass of :class:`OpenCLStream` naming its match program
(``MATCH_SOURCE``, ``MATCH_KERNEL``) and, where it needs them, extra defines,
padding of the processed frames, a local size, or extra per-frame buffers.

Device state of a stream of ``batch`` independent streams, all allocated when
the stream is opened (nothing is allocated per frame):

* ``frames``: the uploaded input frames, (batch, H, W[, 3]) uint8;
* two processed grey buffers, (batch, PROC_H, PITCH) uint8, pixel ``x`` of a
  row at column ``PAD + x``; :meth:`~OpenCLStream.advance` swaps their roles;
* ``maps``: the grid maps, (batch, MAPS_PLANES, GRID_H, GRID_W) int32 planes
  motion, cost, mask, motion image and, for a confidence stream, the runner-up
  cost and the horizontal and vertical texture (``opencl_common.cl``'s
  ``MAP_AT``), so that they come back in one read;
* ``small``: per stream one int32 record of histogram, threshold, projection,
  column top and bottom (the layout of ``opencl_common.cl``), so that the
  results that always come back come back in one read.

A confidence stream (``docs/ALGORITHM.md`` steps 4b and 4c) builds its
programs with ``CONFIDENCE`` and the key format of :func:`key_format`
defined; the other streams' programs hold none of its code. A stream whose
geometry has a ``vertical_range`` (step 3b) holds a
:class:`~bbme.backends.opencl.registration.Registration`, whose moved copy of
the previous frame is what the variants search (:meth:`OpenCLStream.searched`; the
``cpu`` variant reads the previous rows at the shift itself).
"""

from __future__ import annotations

import contextlib
import functools
import weakref
from importlib import resources
from typing import ClassVar

import numpy as np
import pyopencl as cl

from ...frames import Frames
from ...params import check_int
from ...result import StepOutputs
from ..base import Stream
from .transfer import OverlappedCopies, copy_array

__all__ = ["OpenCLStream", "build_program", "kernel_source", "round_up", "fit_local_size", "key_format"]

#: Prepended to every program: the geometry macros and the tie-break helpers.
COMMON_SOURCE = "opencl_common.cl"
PIPELINE_SOURCE = "opencl_pipeline.cl"

# context -> {(source files, build options): built program}; a program is built once per
# context, source and geometry, and forgotten with its context.
_PROGRAMS: "weakref.WeakKeyDictionary[cl.Context, dict]" = weakref.WeakKeyDictionary()


@functools.lru_cache(maxsize=None)
def kernel_source(filename: str) -> str:
    """The text of ``filename`` in :mod:`bbme.kernels` (works from a wheel as from a checkout)."""
    return resources.files("bbme.kernels").joinpath(filename).read_text(encoding="utf-8")


def build_options(defines: dict[str, int]) -> tuple[str, ...]:
    """``-D NAME=value`` for each define, sorted so that equal geometries give equal options."""
    return tuple(f"-D{name}={int(value)}" for name, value in sorted(defines.items()))


def build_program(context: cl.Context, filename: str, defines: dict[str, int]) -> cl.Program:
    """The program of ``opencl_common.cl`` + ``filename`` built with ``defines``, from the cache.

    Raises
    ------
    RuntimeError
        If the device compiler rejects the program; the message carries its log.
    """
    options = build_options(defines)
    programs = _PROGRAMS.setdefault(context, {})
    key = (filename, options)
    if key not in programs:
        source = kernel_source(COMMON_SOURCE) + "\n" + kernel_source(filename)
        try:
            programs[key] = cl.Program(context, source).build(options=list(options))
        except cl.RuntimeError as exc:
            raise RuntimeError(f"building OpenCL program {filename} with {' '.join(options)} failed: {exc}") from exc
    return programs[key]


def cached_program_count(context: cl.Context) -> int:
    """How many programs are cached for ``context``."""
    return len(_PROGRAMS.get(context, {}))


def key_format(block_size: int, extent: int) -> tuple[int, bool]:
    """``(RANK_BITS, WIDE_KEYS)`` of the packed search keys ``(SAD << RANK_BITS) | rank``.

    Ranks run up to ``2 * extent``, SADs up to ``255 * S * S``; keys are 32-bit
    while the largest stays below ``UINT_MAX`` (the "no candidate" key), else
    64-bit.
    """
    rank_bits = (2 * extent).bit_length()
    largest = ((255 * block_size * block_size) << rank_bits) | ((1 << rank_bits) - 1)
    return rank_bits, largest >= 2**32 - 1


def round_up(value: int, multiple: int) -> int:
    return -(-value // multiple) * multiple


def fit_local_size(device: cl.Device, wanted: tuple[int, ...], limit: int | None = None) -> tuple[int, ...]:
    """``wanted`` shrunk (largest dimension halved first) to what ``device`` accepts."""
    limit = min(device.max_work_group_size, limit or device.max_work_group_size)
    sizes = [max(1, min(w, m)) for w, m in zip(wanted, device.max_work_item_sizes)]
    while int(np.prod(sizes)) > limit:
        largest = int(np.argmax(sizes))
        sizes[largest] = max(1, sizes[largest] // 2)
    return tuple(sizes)


class Launch:
    """One kernel with its arguments bound, and its NDRange."""

    def __init__(self, kernel: cl.Kernel, global_size: tuple[int, ...], local_size: tuple[int, ...] | None):
        self.kernel = kernel
        self.local_size = local_size
        self.global_size = tuple(global_size) if local_size is None else tuple(
            round_up(g, l) for g, l in zip(global_size, local_size))

    def enqueue(self, queue: cl.CommandQueue) -> None:
        cl.enqueue_nd_range_kernel(queue, self.kernel, self.global_size, self.local_size)


class OpenCLStream(Stream):
    """``batch`` streams of one geometry on one OpenCL device (see the module docstring).

    Subclasses set ``MATCH_SOURCE`` and ``MATCH_KERNEL`` and may override
    :meth:`frame_padding`, :meth:`match_defines`, :meth:`match_local_size`,
    :meth:`match_global_size` and :meth:`match_arguments`.
    """

    #: File in :mod:`bbme.kernels` holding the match kernel, and the kernel's name.
    MATCH_SOURCE: ClassVar[str] = ""
    MATCH_KERNEL: ClassVar[str] = ""
    #: Planes of the grid maps: motion, cost, mask, motion image; a confidence stream adds
    #: the runner-up cost and the horizontal and vertical texture.
    PLANES: ClassVar[tuple[str, ...]] = ("motion", "cost", "mask", "motion_image")
    CONFIDENCE_PLANES: ClassVar[tuple[str, ...]] = ("second", "texture", "vertical_texture")
    #: 64-bit search keys for confidence streams: None where 32 bits cannot hold every key
    #: (:func:`key_format`); True forces them (to test that path on small geometries).
    WIDE_KEYS: ClassVar[bool | None] = None
    #: True where the match kernel reads the previous frame's rows at the registration's shift
    #: itself instead of searching its moved copy.
    READS_SHIFTED_ROWS: ClassVar[bool] = False

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        batch = check_int("batch", batch, minimum=1)
        super().__init__(backend, geometry, batch, confidence=confidence)
        g = geometry
        self.device: cl.Device = backend.device
        self.context: cl.Context = backend.context
        self.queue = cl.CommandQueue(self.context, self.device)
        self._profiling_queue = None  # made by profiled(), when first asked for
        self.is_gpu = backend.kind == "gpu"
        #: Offsets beyond proc_width - S never fit in the frame, so no kernel looks further.
        self.search_extent = min(g.search_range, g.proc_width - g.block_size)
        pad_left, pad_right = self.frame_padding()
        self.pad = pad_left
        self.pitch = round_up(pad_left + g.proc_width + pad_right, 64)
        self._closed = False
        self._buffers: list[cl.Buffer] = []
        self._pending_upload = None
        self._submitting = False
        self._overlapped: OverlappedCopies | None = None  # made by the first submit()
        self._preloaded = None
        self._preloaded_sets = 0
        self._slot = 0  # the processed buffer that receives the current frame

        self.planes = self.PLANES + (self.CONFIDENCE_PLANES if self.confidence else ())
        self.small_size = g.bins + 1 + 3 * g.grid_width
        self.frames_buffer = self.allocate(batch * g.height * g.width * g.channels)
        self.processed = [self.allocate(batch * g.proc_height * self.pitch) for _ in range(2)]
        maps_shape = (batch, len(self.planes), g.grid_height, g.grid_width)
        self.maps = self.allocate(4 * int(np.prod(maps_shape)))
        self.small = self.allocate(4 * batch * self.small_size)
        self._host = {
            "small": np.zeros((batch, self.small_size), np.int32),
            "maps": np.zeros(maps_shape, np.int32),
        }
        self.registration = None
        if g.vertical_range:
            from .registration import Registration  # it builds on this module's launches

            self.registration = Registration(self)
        self.allocate_extra()
        self._build_pipeline()
        self._build_match()
        self._warm_up()

    # -- hooks for variants -------------------------------------------------------------
    def frame_padding(self) -> tuple[int, int]:
        """Columns of padding left and right of each processed row (kept zero)."""
        return 0, 0

    def allocate_extra(self) -> None:
        """Allocate buffers a variant needs besides the shared ones (use :meth:`allocate`)."""

    def match_defines(self) -> dict[str, int]:
        """Defines of the match program beyond the geometry."""
        return {}

    def match_local_size(self) -> tuple[int, int, int]:
        return fit_local_size(self.device, (16, 4, 1) if self.is_gpu else (8, 1, 1))

    def match_global_size(self) -> tuple[int, int, int]:
        g = self.geometry
        return g.grid_width, g.grid_height, self.batch

    def match_arguments(self, previous: int, current: int) -> tuple:
        """Arguments of the match kernel when slot ``previous`` holds the previous frame."""
        return self.searched(previous), self.processed[current], self.maps

    def searched(self, previous: int) -> cl.Buffer:
        """The previous frame as the search reads it: slot ``previous``, or its registered copy (step 3b)."""
        moved = self.registration is not None and self.registration.registered is not None
        return self.registration.registered if moved else self.processed[previous]

    # -- construction -------------------------------------------------------------------
    def allocate(self, nbytes: int) -> cl.Buffer:
        """A zero-filled device buffer of ``nbytes`` (at least 1), counted by :meth:`memory`."""
        buffer = cl.Buffer(self.context, cl.mem_flags.READ_WRITE, size=max(1, int(nbytes)))
        cl.enqueue_fill_buffer(self.queue, buffer, np.uint8(0), 0, buffer.size)
        self._buffers.append(buffer)
        return buffer

    def geometry_defines(self) -> dict[str, int]:
        g = self.geometry
        return {
            "HEIGHT": g.height, "WIDTH": g.width, "CHANNELS": g.channels, "SCALE": g.scale,
            "PROC_H": g.proc_height, "PROC_W": g.proc_width, "PITCH": self.pitch, "PAD": self.pad,
            "BLOCK_SIZE": g.block_size, "SEARCH_RANGE": g.search_range, "SEARCH_EXTENT": self.search_extent,
            "GRID_H": g.grid_height, "GRID_W": g.grid_width, "BINS": g.bins, "MAPS_PLANES": len(self.planes),
            **self.confidence_defines(),
        }

    def confidence_defines(self) -> dict[str, int]:
        """``CONFIDENCE`` and the search keys' format for a confidence stream; nothing otherwise."""
        if not self.confidence:
            return {}
        rank_bits, wide = key_format(self.geometry.block_size, self.search_extent)
        wide = wide if self.WIDE_KEYS is None else bool(self.WIDE_KEYS) or wide
        return {"CONFIDENCE": 1, "RANK_BITS": rank_bits, "WIDE_KEYS": int(wide)}

    def _build_pipeline(self) -> None:
        g, device = self.geometry, self.device
        tile = fit_local_size(device, (min(32, g.grid_width), min(4, g.grid_height), 1))
        threshold_group = 1
        while threshold_group * 2 <= min(64, device.max_work_group_size):
            threshold_group *= 2
        defines = dict(self.geometry_defines(), TILE_X=tile[0], TILE_Y=tile[1], THRESHOLD_GROUP=threshold_group)
        if not self.is_gpu:
            defines["UNALIGNED_VECTOR_LOADS"] = 1
        program = build_program(self.context, PIPELINE_SOURCE, defines)

        def launch(name, args, global_size, local_size):
            kernel = cl.Kernel(program, name)
            kernel.set_args(*args)
            return Launch(kernel, global_size, local_size)

        rows = g.grid_height * g.block_size  # the rows the search reads
        if self.is_gpu:
            pre = ("preprocess", (g.proc_width, rows, self.batch), fit_local_size(device, (min(g.proc_width, 64), 1, 1)))
        else:
            # One row per work-group: PoCL runs whole work-groups on its threads, so rows spread over the cores.
            pre = ("preprocess_rows", (rows, self.batch), (1, 1))
        self._preprocess = [launch(pre[0], (self.frames_buffer, self.processed[slot]), pre[1], pre[2]) for slot in (0, 1)]
        grid_global = (g.grid_width, g.grid_height, self.batch)
        if self.is_gpu:
            self._reduce = [
                launch("reduce_clear", (self.small,), (max(g.bins, g.grid_width), self.batch), None),
                launch("reduce_histogram", (self.maps, self.small), grid_global, tile),
                launch("reduce_threshold", (self.small,), (threshold_group, self.batch), (threshold_group, 1)),
                launch("reduce_mask", (self.maps, self.small), grid_global, tile),
            ]
        else:
            self._reduce = [launch("reduce_stream", (self.maps, self.small), (self.batch,), (1,))]
        # Step 4c of the current frame, right after its preprocessing (confidence streams).
        self._texture = []
        if self.confidence:
            texture = ("texture", grid_global, tile) if self.is_gpu else ("texture_rows", (g.grid_height, self.batch), (1, 1))
            self._texture = [launch(texture[0], (self.processed[slot], self.maps), texture[1], texture[2])
                             for slot in (0, 1)]

    def _build_match(self) -> None:
        program = build_program(self.context, self.MATCH_SOURCE, dict(self.geometry_defines(), **self.match_defines()))
        local = self.match_local_size()
        self._match = []
        for current in (0, 1):
            kernel = cl.Kernel(program, self.MATCH_KERNEL)
            kernel.set_args(*self.match_arguments(1 - current, current))
            self._match.append(Launch(kernel, self.match_global_size(), local))

    def launches(self) -> list[Launch]:
        """Every kernel launch the stream may enqueue, for both roles of the processed buffers."""
        registration = self.registration.launches() if self.registration is not None else []
        return self._preprocess + self._texture + registration + self._match + self._reduce

    def _warm_up(self) -> None:
        # Some drivers finish compiling a kernel at its first launch (PoCL generates the
        # work-group function for each local size then): launch everything once on the zeroed
        # buffers so that no compilation happens while frames are processed.
        for launch in self.launches():
            launch.enqueue(self.queue)
        self.queue.finish()

    # -- steps --------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"this {self.backend.name} stream was closed")

    def upload(self, frames):
        """Copy host ``frames`` (batch, H, W[, 3]) uint8 to the device; :class:`~bbme.frames.Frames` of any
        kind go through :meth:`upload_frames` (every variant's ``run`` calls this)."""
        self._check_open()
        if isinstance(frames, Frames):
            self.upload_frames(frames)
            return
        expected = (self.batch,) + self.geometry.frame_shape
        if not isinstance(frames, np.ndarray):
            raise TypeError(f"frames must be a numpy.ndarray, got {type(frames).__name__}")
        if frames.dtype != np.uint8:
            raise TypeError(f"frames must have dtype uint8, got {frames.dtype}")
        if frames.shape != expected:
            raise ValueError(f"frames must have shape {expected}, got {frames.shape}")
        frames = np.ascontiguousarray(frames)
        if self._overlapping:
            self._overlapped.upload(frames)
            return
        cl.enqueue_copy(self.queue, self.frames_buffer, frames, is_blocking=False)
        self._pending_upload = frames  # the host array must outlive the asynchronous copy

    def upload_frames(self, frames: Frames) -> None:
        """Host frames through :meth:`upload`; a pyopencl array copied on the device (:func:`copy_array`).

        An array of another context (met only as the CPU stream of a fallback
        from an OpenCL GPU) goes through the host like any device frame.
        """
        self._check_open()
        if frames.location != "opencl" or frames.source.context.int_ptr != self.queue.context.int_ptr:
            super().upload_frames(frames)
            return
        expected = (self.batch,) + self.geometry.frame_shape
        if frames.shape != expected:
            raise ValueError(f"frames must have shape {expected}, got {frames.shape}")
        copy_array(self.queue, self.frames_buffer, frames)
        self._pending_upload = frames.source  # referenced until the copy has run

    @property
    def resident_preload(self) -> bool:
        """On a GPU, preloaded frames stay in device memory (a CPU device's memory is host memory)."""
        return self.is_gpu

    def preload(self, frame_sets):
        """Keep ``frame_sets`` (K, batch, H, W[, 3]) uint8 in one device buffer for :meth:`use_preloaded`."""
        self._check_open()
        expected = (self.batch,) + self.geometry.frame_shape
        frame_sets = np.ascontiguousarray(frame_sets)
        if frame_sets.dtype != np.uint8 or frame_sets.shape[1:] != expected:
            raise ValueError(f"frame_sets must have shape (K, {', '.join(map(str, expected))}) and dtype "
                             f"uint8, got {frame_sets.shape} {frame_sets.dtype}")
        self._preloaded = self.allocate(frame_sets.nbytes)
        cl.enqueue_copy(self.queue, self._preloaded, frame_sets, is_blocking=True)
        self._preloaded_sets = len(frame_sets)

    def use_preloaded(self, k):
        """Copy preloaded set ``k`` into the input buffer, on the device."""
        self._check_open()
        if not 0 <= k < self._preloaded_sets:
            raise IndexError(f"k must be in [0, {self._preloaded_sets}), got {k}")
        size = self.frames_buffer.size
        cl.enqueue_copy(self.queue, self.frames_buffer, self._preloaded, src_offset=k * size, byte_count=size)

    def preprocess(self):
        self._check_open()
        self._preprocess[self._slot].enqueue(self.queue)
        if self._texture:
            self._texture[self._slot].enqueue(self.queue)
        if self.registration is not None:
            self.registration.after_preprocess(self.queue, self._slot)

    def match(self):
        self._check_open()
        self.prepare_search()
        self._match[self._slot].enqueue(self.queue)

    def prepare_search(self) -> None:
        """Enqueue what the search of the current frame reads besides the two frames: the registered
        previous frame (step 3b), and whatever a variant derives from it."""
        if self.registration is not None:
            self.registration.before_search(self.queue, self._slot)

    def reduce(self):
        self._check_open()
        for launch in self._reduce:
            launch.enqueue(self.queue)

    def download(self, maps):
        """The small results, and the maps in one more read when ``maps`` or a confidence stream needs them."""
        self._check_open()
        host = self._host
        fields = maps or self.confidence
        cl.enqueue_copy(self.queue, host["small"], self.small, is_blocking=False)
        if fields:
            cl.enqueue_copy(self.queue, host["maps"], self.maps, is_blocking=False)
        self.synchronize()
        return self._outputs(host, maps)

    def _outputs(self, host: dict[str, np.ndarray], maps: bool) -> list[StepOutputs]:
        """One StepOutputs per stream, copied out of the host arrays ``small`` and ``maps``."""
        fields = maps or self.confidence
        g = self.geometry
        bins, w = g.bins, g.grid_width
        outputs = []
        for b in range(self.batch):
            record = host["small"][b]
            out = StepOutputs(
                histogram=record[:bins].copy(),
                threshold=int(record[bins]),
                projection=record[bins + 1:bins + 1 + w].copy(),
                column_top=record[bins + 1 + w:bins + 1 + 2 * w].copy(),
                column_bottom=record[bins + 1 + 2 * w:bins + 1 + 3 * w].copy(),
            )
            planes = dict(zip(self.planes, host["maps"][b]))
            if fields:
                out.motion = planes["motion"].copy()
                out.cost = planes["cost"].copy()
            if maps:
                out.mask = planes["mask"].astype(bool)
                out.motion_image = planes["motion_image"].astype(np.uint8)
            if self.confidence:
                out.second = planes["second"].copy()
                out.texture = planes["texture"].copy()
                out.vertical_texture = planes["vertical_texture"].copy()
            outputs.append(out)
        return outputs

    # -- overlapping frames --------------------------------------------------------------
    @property
    def _overlapping(self) -> bool:
        return self._overlapped is not None and self._submitting

    def submit(self, frames, *, maps=True):
        """Queue the frame's write (on the upload queue), its kernels and its results' read, and return.

        The write of a frame waits only for the previous frame's preprocessing,
        so on a GPU it overlaps the previous frame's search
        (:class:`~bbme.backends.opencl.transfer.OverlappedCopies`).
        """
        self._check_open()
        if self._overlapped is None:
            self._overlapped = OverlappedCopies(self)
        self._submitting = True
        try:
            self.upload(frames)  # Frames of any kind go on to upload_frames
            self.preprocess()
            self._overlapped.input_consumed()
            self._queue_search(lambda: (maps, *self._overlapped.start_download(with_maps=maps or self.confidence)))
        finally:
            self._submitting = False

    def collect(self):
        self._check_open()
        if not self._pending:
            raise RuntimeError("collect() without a frame submitted and not yet collected")
        ticket = self._pending.popleft()
        if ticket is None:
            return None
        maps, slot, events = ticket
        return self._outputs(self._overlapped.finish_download(slot, events), maps)

    def advance(self):
        self._check_open()
        self._slot = 1 - self._slot

    def synchronize(self):
        self._check_open()
        self.queue.finish()
        self._pending_upload = None

    @contextlib.contextmanager
    def profiled(self):
        """Within this context the stream enqueues on a profiling queue of its device, so that
        events (and markers, ``cl.enqueue_marker(stream.queue)``) carry the device's timestamps.

        Every launch takes its queue when enqueued, so nothing else changes; the
        ordinary queue, without profiling's bookkeeping, comes back on exit.
        """
        self._check_open()
        self.queue.finish()
        ordinary = self.queue
        if self._profiling_queue is None:
            self._profiling_queue = cl.CommandQueue(self.context, self.device,
                                                    properties=cl.command_queue_properties.PROFILING_ENABLE)
        self.queue = self._profiling_queue
        try:
            yield self.queue
        finally:
            self.queue.finish()
            self.queue = ordinary

    def memory(self):
        if self._closed:
            return {"device": 0, "host": 0}
        overlapped = self._overlapped.nbytes if self._overlapped is not None else 0
        return {
            "device": sum(buffer.size for buffer in self._buffers),
            "host": sum(array.nbytes for array in self._host.values()) + overlapped,
        }

    def close(self):
        if self._closed:
            return
        self.queue.finish()
        if self._overlapped is not None:
            self._overlapped.close()
            self._overlapped = None
        self._preprocess = self._texture = self._match = self._reduce = []  # the kernels hold the buffers
        self.registration = None
        for buffer in self._buffers:
            buffer.release()
        self._buffers.clear()
        self._pending_upload = self._preloaded = self._profiling_queue = None
        self._closed = True
