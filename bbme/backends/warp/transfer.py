"""The copies of a Warp CUDA stream: frames in (from pinned host memory or from device arrays), results out.

Every buffer a frame uses is chosen by its *slot*, the processed-frame slot
(0 or 1) of the stream that the frame becomes current in, so that frame
``i`` uses slot ``i % 2`` throughout. Host frames are copied (by up to four
host threads for frames of 1 MiB and more) into pinned staging buffer
``slot``, then to input buffer ``slot`` on the stream's own *upload* CUDA
stream, and the compute stream (the device's current Warp stream, which the
kernels run on; it follows Warp's current stream if the caller changes it)
waits for that copy. So the host-to-device copy of one frame runs while the
kernels of the previous frame do, into the other input buffer. An input
buffer takes a frame again once the compute stream has passed the
preprocessing that read it two frames before (an event); a staging buffer
once its copy of two frames before is done.

Device frames are copied on the device, on the compute stream, straight from
the caller's array into the input buffer; no host copy. Where the array
names the producer's stream (``__cuda_array_interface__``'s ``stream``), the
compute stream first waits for it (an event, not a device-wide sync), and
the producer's stream then waits for the copy, so the producer may write the
next frame into the same buffer at once. A Warp array is read on the compute
stream, Warp's current stream, after what was queued there before and before
what is queued there after, so neither waits; one written on another Warp
stream is ordered by its writer (``wp.Stream.wait_stream``), as everywhere in
Warp. DLPack tensors are viewed with ``__dlpack__(stream=<the compute
stream>)``, which asks the producer to order them before that stream's work;
their producer's stream is not known, so the host waits for the copy itself
(an event) before the call returns.

A frame written straight into the next staging buffer (``next_staging``,
``Detector.frame_buffer()``) skips the host copy: a camera or decoder that
fills it leaves only the host-to-device copy.

Results come back into two pinned sets of host mirrors, one per slot, so that
a frame's results can be read while the next frame's are being copied; the
``graph`` variant captures the copy into each slot's mirror in that slot's
graph.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ...frames import Frames

__all__ = ["CudaTransfers", "ParallelCopy", "device_view"]

#: Below this many bytes a frame is copied by one thread; a 640x480 BGR frame (0.9 MB) is: in four bands it
#: was not measured faster (bench/results/2026-12-21-gpu-transfers.md).
PARALLEL_COPY_BYTES = 1 << 20


class ParallelCopy:
    """``np.copyto`` of a large array in row bands on several threads (NumPy releases the GIL while copying).

    ``workers`` defaults to a quarter of the cores, at most four: enough to
    reach the memory bandwidth without taking the machine.
    """

    def __init__(self, workers: int | None = None):
        if workers is None:
            workers = min(4, max(1, (os.cpu_count() or 1) // 4))
        self.workers = workers
        self._pool = ThreadPoolExecutor(workers - 1, thread_name_prefix="bbme-staging") if workers > 1 else None

    def copy(self, destination: np.ndarray, source: np.ndarray) -> None:
        if self._pool is None or source.nbytes < PARALLEL_COPY_BYTES:
            np.copyto(destination, source)
            return
        rows_out = destination.reshape(-1, destination.shape[-1])
        rows_in = source.reshape(-1, source.shape[-1])
        edges = np.linspace(0, len(rows_in), self.workers + 1).astype(int)
        bands = list(zip(edges[:-1], edges[1:]))
        pending = [self._pool.submit(np.copyto, rows_out[a:b], rows_in[a:b]) for a, b in bands[1:]]
        try:
            np.copyto(rows_out[bands[0][0]:bands[0][1]], rows_in[bands[0][0]:bands[0][1]])
        finally:
            for done in pending:
                done.result()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


def device_view(frames: Frames, device):
    """A ``warp.array`` (batch, H, W, C) uint8 over device frames, without a copy (their own view if made)."""
    import warp as wp

    if frames.view is not None and len(frames.view.shape) == 4:
        return frames.view
    shape, strides = frames.layout4()
    return wp.array(ptr=frames.pointer, dtype=wp.uint8, shape=shape, strides=strides, device=device)


class CudaTransfers:
    """The double-buffered copies of one Warp CUDA stream (see the module docstring).

    Parameters
    ----------
    device : warp.Device
    frames_shape, summary_shape, maps_shape : tuple of int
        Shapes of an input buffer and of the two result buffers.
    host_array : callable
        ``(name, shape, dtype) -> warp.array``: the stream's pinned allocator (which counts memory).
    lock : threading.RLock
        The device's lock, held around every Warp call.
    """

    SLOTS = 2

    def __init__(self, device, *, frames_shape, summary_shape, maps_shape, host_array, lock):
        import warp as wp

        self._wp = wp
        self._lock = lock
        self.device = device
        self.compute = wp.get_stream(device)
        self.upload_stream = wp.Stream(device)
        slots = range(self.SLOTS)
        self._staging = [host_array(f"staging{k}", frames_shape, wp.uint8) for k in slots]
        self._staging_views = [a.numpy() for a in self._staging]
        self._uploaded = [wp.Event(device) for _ in slots]  # staging k copied into input buffer k
        self._read = [wp.Event(device) for _ in slots]  # input buffer k read by its frame's preprocessing
        self._staging_busy = [False] * self.SLOTS  # staging k's copy may still be running
        self._input_busy = [False] * self.SLOTS  # input k's preprocessing may still be queued
        self.summary_host = [host_array(f"summary{k}", summary_shape, wp.int32) for k in slots]
        self.maps_host = [host_array(f"maps{k}", maps_shape, wp.int32) for k in slots]
        self.summary_views = [a.numpy() for a in self.summary_host]
        self.maps_views = [a.numpy() for a in self.maps_host]
        self._downloaded = [wp.Event(device) for _ in slots]
        self._copier = ParallelCopy()
        self._producers: dict[int, object] = {}  # producer stream handle -> warp.Stream over it
        self._copied = wp.Event(device)  # a device frame copied, where its producer's stream is unknown

    def follow_current_stream(self) -> None:
        """Make the device's current Warp stream the compute stream, where the kernels will run.

        Warp launches on the device's current stream; if the caller changed
        it (``wp.set_stream``), the new stream first waits for the old one,
        so that this frame's copies and kernels stay after the last frame's.
        """
        current = self._wp.get_stream(self.device)
        if current is not self.compute:
            with self._lock:
                current.wait_stream(self.compute)
            self.compute = current

    def next_staging(self, slot: int) -> np.ndarray:
        """Pinned staging buffer ``slot``, once it is free: a frame written into it is not copied on the
        host (see :meth:`upload_host`)."""
        if self._staging_busy[slot]:
            self._wp.synchronize_event(self._uploaded[slot])  # read by its copy of two frames ago
            self._staging_busy[slot] = False
        return self._staging_views[slot]

    def upload_host(self, frames: np.ndarray, destination, slot: int) -> None:
        """Queue the copy of host ``frames`` (an input buffer's shape) into input buffer ``destination``
        of ``slot``. Frames that are staging buffer ``slot`` itself (written through
        :meth:`next_staging`) go to the device without a host copy."""
        wp = self._wp
        self.follow_current_stream()
        staging = self.next_staging(slot)
        if frames.ctypes.data != staging.ctypes.data:
            self._copier.copy(staging, frames)
        with self._lock:
            if self._input_busy[slot]:
                self.upload_stream.wait_event(self._read[slot])  # read by its preprocessing two frames ago
            wp.copy(destination, self._staging[slot], stream=self.upload_stream)
            self.upload_stream.record_event(self._uploaded[slot])
            self.compute.wait_event(self._uploaded[slot])
        self._staging_busy[slot] = True

    def input_read(self, slot: int) -> None:
        """Mark the end of what reads input buffer ``slot``, queued on the compute stream (its preprocessing)."""
        with self._lock:
            self.compute.record_event(self._read[slot])
        self._input_busy[slot] = True

    def upload_device(self, frames: Frames, destination) -> None:
        """Queue the device-to-device copy of CUDA ``frames`` into ``destination``, in the producer's order.

        Where the producer's stream is known, it waits for the copy; a Warp
        array is in the compute stream's order already; otherwise (a DLPack
        tensor, an interface without a stream) the host waits for the copy
        (microseconds, after the work already queued), so that either way the
        caller may write into its array once this returns.
        """
        self.follow_current_stream()
        source = frames.view if frames.protocol == "warp" and frames.contiguous else device_view(frames, self.device)
        producer = self._producer(frames.stream)
        in_order = producer is not None or frames.protocol == "warp"
        with self._lock:
            if producer is not None:
                self.compute.wait_stream(producer)
            self._wp.copy(destination, source, stream=self.compute)  # contiguous: by bytes, whatever the shape
            if producer is not None:
                producer.wait_stream(self.compute)
            elif not in_order:
                copied = self.compute.record_event(self._copied)
        if not in_order:
            self._wp.synchronize_event(copied)

    def _producer(self, handle: int | None):
        if handle is None:
            return None
        stream = self._producers.get(handle)
        if stream is None:
            if handle == int(self.compute.cuda_stream or 0):
                return None  # already in order
            with self._lock:
                stream = self._producers[handle] = self._wp.Stream(self.device, cuda_stream=handle)
        return stream

    def copy_results(self, slot: int, summary, maps=None) -> None:
        """Queue the copies of ``summary`` (if given) and ``maps`` (if given) into mirror ``slot`` on the
        compute stream (also while a graph is being captured there). The caller holds the lock."""
        if summary is not None:
            self._wp.copy(self.summary_host[slot], summary, stream=self.compute)
        if maps is not None:
            self._wp.copy(self.maps_host[slot], maps, stream=self.compute)

    def results_queued(self, slot: int) -> None:
        """Mark the end of mirror ``slot``'s copies, queued; :meth:`finish_download` waits for the mark.
        The caller holds the lock."""
        self.compute.record_event(self._downloaded[slot])

    def finish_download(self, slot: int) -> tuple[np.ndarray, np.ndarray]:
        """Wait for mirror ``slot``'s copies; its summary and maps as NumPy views (read them before the
        slot's next frame)."""
        self._wp.synchronize_event(self._downloaded[slot])
        return self.summary_views[slot], self.maps_views[slot]

    def synchronize(self) -> None:
        self._wp.synchronize_stream(self.upload_stream)
        self._wp.synchronize_stream(self.compute)

    def close(self) -> None:
        self.synchronize()
        self._copier.close()
        self._producers.clear()
        self._staging_views = self.summary_views = self.maps_views = []
