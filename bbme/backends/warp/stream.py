"""The stream every Warp variant shares: buffers, upload, preprocess, reduce, download.

A variant subclasses :class:`WarpStream` and implements ``_match_kernels``. The
launches of each step live in ``_preprocess_kernels``, ``_search_kernels``
(the registration of step 3b where the geometry asks for it, then
``_match_kernels``) and ``_reduce_kernels``, which only enqueue work, so that
the ``graph`` variant can capture them. Everything a stream needs is allocated and compiled when it
is opened; processing a frame allocates nothing on the device or the host.

Every Warp call of a step runs holding the device's lock
(:func:`~bbme.backends.warp.device_lock.device_lock`), so that streams in
several threads never share Warp's process-wide state.
"""

from __future__ import annotations

import numpy as np

from ...frames import Frames
from ...params import check_int
from ...result import StepOutputs
from ..base import Stream
from .device_lock import device_lock
from .registration import Registration
from .transfer import CudaTransfers

# Planes of the maps array, as the kernels write them; a confidence stream has the last three too.
MOTION, COST, MASK, IMAGE, SECOND, TEXTURE, VERTICAL_TEXTURE = range(7)


class WarpStream(Stream):
    """Device state of ``batch`` streams on one Warp device.

    Device buffers (``inputs`` are (batch, H, W, channels); grey input has one channel)::

        inputs[0..1] (batch, H, W, C) uint8       the uploaded input frames, one buffer per processed-frame
                                                  slot on CUDA (so a frame's upload overlaps the previous
                                                  frame's kernels), one buffer for both on the CPU
        proc[0..1]  (batch, PH, PW) uint8         processed frames; ``advance`` swaps their roles
        maps        (batch, P, grid_h, grid_w)    int32 planes: motion, cost, mask, motion image, and
                                                  for a confidence stream (P = 7) runner-up and the
                                                  horizontal and vertical texture
        summary     (batch, L) int32              threshold, projection, column extents, histogram

    A confidence stream (``docs/ALGORITHM.md`` steps 4b and 4c) runs the
    variant's confidence search kernel and the texture kernel, launched with
    the preprocessing; its maps come back every frame, in the same one copy.

    On CUDA the copies are :class:`~bbme.backends.warp.transfer.CudaTransfers`
    (double-buffered pinned staging, an upload stream of the stream's own,
    pinned result mirrors), device frames are copied on the device, and
    :meth:`submit` queues a frame without waiting for the previous one's
    results. Everything a frame uses twice over (its input buffer, its
    staging buffer, its result mirror) is chosen by its processed-frame slot,
    so that the two graphs of the ``graph`` variant, one per slot, hold
    their frame's whole path, the copy of its results included.
    """

    #: Threads per CUDA thread block of the two reduction passes (the CPU runs one lane per block).
    ROW_THREADS = 64
    COLUMN_THREADS = 32

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        batch = check_int("batch", batch, minimum=1)
        super().__init__(backend, geometry, batch, confidence=confidence)
        import warp as wp

        from bbme.kernels import warp_common, warp_reduce

        self._wp = wp
        self._common = warp_common
        self.device = backend.device
        self.is_cuda = bool(self.device.is_cuda)
        self.closed = False
        # WarpBackend.open_stream holds it while the stream allocates, loads and captures.
        self._lock = device_lock(self.device)
        g = geometry
        dev = self.device
        #: Largest useful offset: no candidate further than PW - S from its block lies inside the frame.
        self.reach = min(g.search_range, g.proc_width - g.block_size)
        self._frames_shape = (batch, g.height, g.width, g.channels)
        self._input_shape = (batch, *g.frame_shape)
        self._hist_offset = 1 + 3 * g.grid_width
        summary_len = warp_reduce.summary_width(g.grid_width, g.bins)

        self._device_arrays = {}
        self._host_arrays = {}
        inputs = [self._device_array(f"inputs{i}", self._frames_shape, wp.uint8) for i in range(2 if self.is_cuda else 1)]
        self._inputs = inputs if self.is_cuda else inputs * 2
        self._proc = [self._device_array(f"proc{i}", (batch, g.proc_height, g.proc_width), wp.uint8)
                      for i in range(2)]
        self._cur = 0  # index in _proc of the current frame; the other is the previous one
        maps_shape = (batch, 7 if self.confidence else 4, g.grid_height, g.grid_width)
        self._maps = self._device_array("maps", maps_shape, wp.int32)
        self._summary = self._device_array("summary", (batch, summary_len), wp.int32)

        if self.is_cuda:
            self._transfers = CudaTransfers(dev, frames_shape=self._frames_shape, summary_shape=(batch, summary_len),
                                            maps_shape=maps_shape, host_array=self._host_array, lock=self._lock)
            self._input_view = None
        else:
            self._transfers = None
            self._summary_view = self._summary.numpy()
            self._maps_view = self._maps.numpy()
            self._input_view = self._inputs[0].numpy()

        self._rows_kernel = warp_reduce.reduce_rows_kernel(warp_reduce.histogram_width(g.bins))
        self._columns_kernel = warp_reduce.reduce_columns_kernel()
        #: Step 3b: the previous frame moved vertically before the search; None without it.
        self.registration = Registration(self) if g.vertical_range else None
        self._allocate()
        self._load()

    # -- set-up hooks ------------------------------------------------------
    def _allocate(self) -> None:
        """Allocate a variant's extra buffers (with :meth:`_device_array`)."""

    def _kernel_modules(self) -> list[tuple[object, int | None]]:
        """``(warp module, block_dim)`` pairs to compile at open; ``None`` is Warp's default."""
        modules = [
            (self._common.preprocess.module, None),
            (self._rows_kernel.module, self.ROW_THREADS),
            (self._columns_kernel.module, self.COLUMN_THREADS),
        ]
        if self.confidence:
            modules.append((self._common.texture.module, None))
        if self.registration is not None:
            modules += self.registration.modules()
        return modules

    def _load(self) -> None:
        # Compile (or fetch from Warp's kernel cache) now, never inside process().
        for module, block_dim in self._kernel_modules():
            self._wp.load_module(module, device=self.device, block_dim=self._threads(block_dim))

    def _device_array(self, name, shape, dtype):
        array = self._wp.zeros(shape, dtype=dtype, device=self.device)
        self._device_arrays[name] = array
        return array

    def _host_array(self, name, shape, dtype):
        array = self._wp.zeros(shape, dtype=dtype, device="cpu", pinned=True)
        self._host_arrays[name] = array
        return array

    def _threads(self, block_dim: int | None) -> int | None:
        """CUDA block size for a launch; the CPU always runs one lane per block."""
        if block_dim is None:
            return None
        return block_dim if self.is_cuda else 1

    # -- launching ---------------------------------------------------------
    def _launch_rows(self, kernel, rows: int, columns: int, inputs: list) -> None:
        """Launch a ``row0``-first kernel over (batch, rows, columns)."""
        self._wp.launch(kernel, dim=(self.batch, rows, columns), inputs=[0, *inputs], device=self.device)

    def _launch_strided(self, kernel, rows: int, width: int, inputs: list) -> None:
        """Launch a ``row0``-first kernel whose threads stride along rows of ``width`` items.

        On CUDA one thread per item; on the CPU one thread per row, which
        saves the per-thread index computation of the CPU's serial launch.
        """
        lanes = width if self.is_cuda else 1
        self._launch_rows(kernel, rows, lanes, [*inputs, lanes])

    @property
    def _current(self):
        return self._proc[self._cur]

    @property
    def _previous(self):
        """The previous frame as the search reads it: its buffer, or its registered copy (step 3b)."""
        return self._proc[1 - self._cur] if self.registration is None else self.registration.registered

    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError(f"this {type(self).__name__} of backend {self.backend.name!r} is closed")

    # -- steps -------------------------------------------------------------
    def upload(self, frames: np.ndarray) -> None:
        """Copy ``frames`` (batch, H, W) or (batch, H, W, 3) uint8 to the device (only the frames);
        :class:`~bbme.frames.Frames` of any kind go through :meth:`upload_frames`."""
        self._check_open()
        if isinstance(frames, Frames):
            self.upload_frames(frames)
            return
        if not isinstance(frames, np.ndarray):
            raise TypeError(f"frames must be a numpy.ndarray of uint8, got {type(frames).__name__}")
        if frames.dtype != np.uint8:
            raise TypeError(f"frames must have dtype uint8, got {frames.dtype}")
        if frames.shape != self._input_shape:
            raise ValueError(f"frames must have shape {self._input_shape} (batch, *frame shape), got {frames.shape}")
        frames = frames.reshape(self._frames_shape)
        if self.is_cuda:
            self._transfers.upload_host(frames, self._inputs[self._cur], self._cur)
        else:
            np.copyto(self._input_view, frames)  # host memory: no Warp call

    def input_buffer(self) -> np.ndarray | None:
        """On CUDA, the pinned staging buffer (batch, H, W[, 3]) the next upload reads without a host copy."""
        self._check_open()
        if not self.is_cuda:
            return None
        return self._transfers.next_staging(self._cur).reshape(self._input_shape)

    def upload_frames(self, frames: Frames) -> None:
        """Host frames through :meth:`upload`; CUDA frames copied on the device into the input buffer."""
        self._check_open()
        if frames.location != "cuda" or not self.is_cuda:
            super().upload_frames(frames)
            return
        if frames.shape != self._input_shape:
            raise ValueError(f"frames must have shape {self._input_shape} (batch, *frame shape), got {frames.shape}")
        self._transfers.upload_device(frames, self._inputs[self._cur])

    @property
    def resident_preload(self) -> bool:
        """On CUDA, preloaded frames stay in device memory (on the CPU, device memory is host memory)."""
        return self.is_cuda

    def preload(self, frame_sets: np.ndarray) -> None:
        """Keep ``frame_sets`` (K, batch, H, W[, 3]) uint8 in device memory for :meth:`use_preloaded`."""
        self._check_open()
        frame_sets = np.ascontiguousarray(frame_sets)
        if frame_sets.dtype != np.uint8 or frame_sets.shape[1:] != self._input_shape:
            raise ValueError(f"frame_sets must have shape (K, {', '.join(map(str, self._input_shape))}) "
                             f"and dtype uint8, got {frame_sets.shape} {frame_sets.dtype}")
        # Flat, since Warp arrays have at most four dimensions; use_preloaded copies by offset.
        with self._lock:
            sets = self._wp.array(frame_sets.ravel(), dtype=self._wp.uint8, device=self.device)
        self._device_arrays["preloaded"] = sets
        self._preloaded = sets

    def use_preloaded(self, k: int) -> None:
        """Copy preloaded set ``k`` into the current slot's input buffer on the device, which its graph reads."""
        self._check_open()
        size = self._inputs[0].size
        if not 0 <= k < self._preloaded.size // size:
            raise IndexError(f"k must be in [0, {self._preloaded.size // size}), got {k}")
        with self._lock:
            self._wp.copy(self._inputs[self._cur], self._preloaded, src_offset=k * size, count=size)

    def _preprocess_kernels(self, slot: int) -> None:
        """Preprocess the uploaded frames into processed-frame buffer ``slot``."""
        g = self.geometry
        self._launch_strided(self._common.preprocess, g.proc_height, g.proc_width,
                             [self._inputs[slot], self._proc[slot], g.channels, g.scale])
        if self.confidence:
            # Step 4c needs only the current frame.
            self._launch_strided(self._common.texture, g.grid_height, g.grid_width,
                                 [self._proc[slot], self._maps, g.block_size])

    def _search_kernels(self) -> None:
        """Enqueue step 3b where the geometry asks for it, then the block search."""
        if self.registration is not None:
            self._register_kernels()
        self._match_kernels()

    def _register_kernels(self) -> None:
        """Enqueue the registration of the previous frame (and what a variant derives from it)."""
        self.registration.launch(self._cur)

    def _match_kernels(self) -> None:
        """Enqueue the block search of the current frame in the previous one (each variant's own)."""
        raise NotImplementedError

    # -- what the graph variant captures and replays -------------------------------------------
    @property
    def current_slot(self) -> int:
        """Which processed-frame buffer (0 or 1) receives the current frame."""
        return self._cur

    def capture_frame(self, slot: int):
        """A graph of one whole frame's launches (steps 1-8) with buffer ``slot`` as the current one;
        on CUDA it ends with the copy of the results into the slot's pinned mirror (see
        :meth:`start_download`'s ``copies_queued``).

        The caller holds the device lock (a CPU capture is process-wide in
        Warp); the modules are loaded at open, so the capture loads none.
        """
        wp = self._wp
        saved = self._cur
        self._cur = slot
        try:
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                self._preprocess_kernels(slot)
                self._search_kernels()
                self._reduce_kernels()
                if self.is_cuda:
                    # Into the slot's pinned mirror; the maps every frame where a confidence stream needs them.
                    self._transfers.copy_results(slot, self._summary, self._maps if self.confidence else None)
        finally:
            self._cur = saved
        return capture.graph

    def replay(self, graph) -> None:
        """Launch the graph of :meth:`capture_frame` for the current slot."""
        self._check_open()
        with self._lock:
            self._wp.capture_launch(graph)
            self._input_read()

    def preprocess(self) -> None:
        self._check_open()
        with self._lock:
            self._preprocess_kernels(self._cur)
            self._input_read()

    def _input_read(self) -> None:
        """After the current slot's preprocessing is queued: its input buffer may take a frame again then."""
        if self.is_cuda:
            self._transfers.input_read(self._cur)

    def match(self) -> None:
        self._check_open()
        with self._lock:
            self._search_kernels()

    def reduce(self) -> None:
        self._check_open()
        with self._lock:
            self._reduce_kernels()

    def _reduce_kernels(self) -> None:
        g, wp = self.geometry, self._wp
        self._summary.zero_()
        wp.launch_tiled(self._rows_kernel, dim=(self.batch, g.grid_height),
                        inputs=[self._maps, self._summary, g.grid_width, g.search_range, self._hist_offset],
                        block_dim=self._threads(self.ROW_THREADS), device=self.device)
        wp.launch_tiled(self._columns_kernel, dim=(self.batch, g.grid_width),
                        inputs=[self._maps, self._summary, g.grid_height, g.grid_width, g.bins, self._hist_offset],
                        block_dim=self._threads(self.COLUMN_THREADS), device=self.device)

    def download(self, maps: bool, *, copies_queued: bool = False) -> list[StepOutputs]:
        """Wait for the device; return the small results, and the maps when ``maps`` is true
        (motion, cost, runner-up and both textures always for a confidence stream).
        ``copies_queued``: see :meth:`start_download`."""
        self._check_open()
        if not self.is_cuda:
            return self._outputs(self._summary_view, self._maps_view, maps)
        return self.finish_download(self.start_download(maps, copies_queued=copies_queued))

    def start_download(self, maps: bool, *, copies_queued: bool = False) -> tuple[int, bool]:
        """On CUDA, queue the copy of this frame's results into the current slot's pinned mirror; the
        ticket :meth:`finish_download` waits on.

        ``copies_queued``: a replayed graph of :meth:`capture_frame` has
        queued the copy of the summary, and of the maps for a confidence
        stream; only the maps that ``maps`` asks for besides are copied here.
        """
        slot, with_maps = self._cur, maps or self.confidence
        summary = None if copies_queued else self._summary
        planes = self._maps if with_maps and not (copies_queued and self.confidence) else None
        with self._lock:
            if summary is not None or planes is not None:
                self._transfers.copy_results(slot, summary, planes)
            self._transfers.results_queued(slot)
        return slot, maps

    def finish_download(self, ticket: tuple[int, bool]) -> list[StepOutputs]:
        """Wait for the copy of :meth:`start_download`'s ticket; the outputs it holds."""
        slot, maps = ticket
        return self._outputs(*self._transfers.finish_download(slot), maps)

    def _outputs(self, summary: np.ndarray, planes_of: np.ndarray, maps: bool) -> list[StepOutputs]:
        """One StepOutputs per stream, copied out of the host views of ``summary`` and the maps."""
        fields = maps or self.confidence
        g = self.geometry
        gw, off = g.grid_width, self._hist_offset
        outputs = []
        for b in range(self.batch):
            row = summary[b]
            out = StepOutputs(
                histogram=row[off:off + g.bins].copy(),
                threshold=int(row[0]),
                projection=row[1:1 + gw].copy(),
                column_top=row[1 + gw:1 + 2 * gw].copy(),
                column_bottom=row[1 + 2 * gw:1 + 3 * gw].copy(),
            )
            planes = planes_of[b]
            if fields:
                out.motion = planes[MOTION].copy()
                out.cost = planes[COST].copy()
            if maps:
                out.mask = planes[MASK].astype(bool)
                out.motion_image = planes[IMAGE].astype(np.uint8)
            if self.confidence:
                out.second = planes[SECOND].copy()
                out.texture = planes[TEXTURE].copy()
                out.vertical_texture = planes[VERTICAL_TEXTURE].copy()
            outputs.append(out)
        return outputs

    # -- overlapping frames (CUDA) -------------------------------------------
    def submit(self, frames, *, maps: bool = True) -> None:
        """On CUDA, queue the frame's copies and kernels and its results' copy, and return: the frame's
        upload overlaps the previous frame's kernels. On the CPU, compute now (as :class:`Stream`)."""
        if not self.is_cuda:
            super().submit(frames, maps=maps)
            return
        self._check_open()
        self.upload(frames)  # Frames of any kind go on to upload_frames
        self.preprocess()
        self._queue_search(lambda: self.start_download(maps))

    def collect(self) -> list[StepOutputs] | None:
        if not self.is_cuda:
            return super().collect()
        self._check_open()
        ticket = super().collect()  # the oldest queued ticket, or Stream's error when none is
        return None if ticket is None else self.finish_download(ticket)

    def advance(self) -> None:
        """Swap the roles of the two processed-frame buffers (no copy)."""
        self._check_open()
        self._cur = 1 - self._cur

    def synchronize(self) -> None:
        self._check_open()
        if self.is_cuda:
            self._transfers.synchronize()

    def memory(self) -> dict[str, int]:
        """Bytes held: ``device`` (Warp arrays on the stream's device, host RAM for
        ``warp:cpu``) and ``host`` (pinned staging and result buffers, CUDA only)."""
        return {
            "device": sum(a.capacity for a in self._device_arrays.values()),
            "host": sum(a.capacity for a in self._host_arrays.values()),
        }

    def close(self) -> None:
        if self.closed:
            return
        if self.is_cuda:
            self._transfers.close()
        with self._lock:  # arrays are freed here, and a capture elsewhere must not see it
            self._release()
            self._device_arrays.clear()
            self._host_arrays.clear()
            self._inputs = self._proc = self._maps = self._summary = self.registration = None
            self._transfers = self._input_view = self._summary_view = self._maps_view = None
        self.closed = True

    def _release(self) -> None:
        """Release a variant's extra resources (its arrays in the tables go with the base's)."""
