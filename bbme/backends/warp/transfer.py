"""The copies of a Warp CUDA stream: frames in (from pinned host memory or from device arrays), results out.

Host frames go through two pinned staging buffers and two device *landing*
buffers. A frame's values are copied (by up to four host threads for large
frames) into staging buffer ``k``, copied to landing buffer ``k`` on the
stream's own *upload* CUDA stream, and from there, on the compute stream
(the device's current Warp stream, which the kernels run on), into the input
buffer the kernels read (the compute stream follows Warp's current stream
if the caller changes it). So the host-to-device copy of one frame runs while
the kernels of the previous frame do, and the kernels wait only for a
device-to-device copy of a few microseconds. Each buffer is reused two
frames later, after the events that say it is free.

Device frames are copied on the device, on the compute stream, straight from
the caller's array into the input buffer; no host copy. Where the array
names the producer's stream (``__cuda_array_interface__``'s ``stream``), the
compute stream first waits for it (an event, not a device-wide sync), and
the producer's stream then waits for the copy, so the producer may write the
next frame into the same buffer at once. DLPack tensors are viewed with
``__dlpack__(stream=<the compute stream>)``, which asks the producer to order
them before that stream's work; their producer's stream is not known, so the
host waits for the copy itself (an event) before the call returns.

A frame written straight into the next staging buffer (``next_staging``,
``Detector.frame_buffer()``) skips the host copy: a camera or decoder that
fills it leaves only the host-to-device copy.

Results come back into two pinned sets of host mirrors, so that a frame's
results can be read while the next frame's are being copied.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ...frames import Frames

__all__ = ["CudaTransfers", "ParallelCopy", "device_view"]

#: Below this many bytes a frame is copied by one thread.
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
        Shapes of the input buffer and the two result buffers.
    host_array, device_array : callable
        ``(name, shape, dtype) -> warp.array``: the stream's allocators (which count memory).
    lock : threading.RLock
        The device's lock, held around every Warp call.
    """

    SLOTS = 2

    def __init__(self, device, *, frames_shape, summary_shape, maps_shape, host_array, device_array, lock):
        import warp as wp

        self._wp = wp
        self._lock = lock
        self.device = device
        self.compute = wp.get_stream(device)
        self.upload_stream = wp.Stream(device)
        slots = range(self.SLOTS)
        self._staging = [host_array(f"staging{k}", frames_shape, wp.uint8) for k in slots]
        self._staging_views = [a.numpy() for a in self._staging]
        self._landing = [device_array(f"landing{k}", frames_shape, wp.uint8) for k in slots]
        self._uploaded = [wp.Event(device) for _ in slots]  # staging k copied into landing k
        self._landed = [wp.Event(device) for _ in slots]  # landing k copied into the input buffer
        self._used = [False] * self.SLOTS  # staging k's copy may still be running
        self._landing_used = [False] * self.SLOTS  # landing k's copy into the input may still be queued
        self._next_upload = 0
        self.summary_host = [host_array(f"summary{k}", summary_shape, wp.int32) for k in slots]
        self.maps_host = [host_array(f"maps{k}", maps_shape, wp.int32) for k in slots]
        self.summary_views = [a.numpy() for a in self.summary_host]
        self.maps_views = [a.numpy() for a in self.maps_host]
        self._downloaded = [wp.Event(device) for _ in slots]
        self._next_download = 0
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

    def next_staging(self) -> np.ndarray:
        """The pinned staging buffer the next upload reads, once it is free: a frame written into it
        is not copied on the host (see :meth:`upload_host`)."""
        k = self._next_upload
        if self._used[k]:
            self._wp.synchronize_event(self._uploaded[k])  # read by its copy of two frames ago
            self._used[k] = False
        return self._staging_views[k]

    def upload_host(self, frames: np.ndarray, destination) -> None:
        """Queue the copy of host ``frames`` (the input buffer's shape) into ``destination``.

        Frames that are the next staging buffer itself (written through
        :meth:`next_staging`) go to the device without a host copy.
        """
        wp = self._wp
        self.follow_current_stream()
        staging = self.next_staging()
        k = self._next_upload
        self._next_upload = (k + 1) % self.SLOTS
        if frames.ctypes.data != staging.ctypes.data:
            self._copier.copy(staging, frames)
        with self._lock:
            if self._landing_used[k]:
                self.upload_stream.wait_event(self._landed[k])  # landing k was emptied two frames ago
            wp.copy(self._landing[k], self._staging[k], stream=self.upload_stream)
            self.upload_stream.record_event(self._uploaded[k])
            self.compute.wait_event(self._uploaded[k])
            wp.copy(destination, self._landing[k], stream=self.compute)
            self.compute.record_event(self._landed[k])
        self._used[k] = self._landing_used[k] = True

    def upload_device(self, frames: Frames, destination) -> None:
        """Queue the device-to-device copy of CUDA ``frames`` into ``destination``, in the producer's order.

        Where the producer's stream is known, it waits for the copy; where it
        is not (a DLPack tensor, an interface without a stream), the host
        waits for the copy (microseconds, after the work already queued), so
        that either way the caller may write into its array once this returns.
        """
        self.follow_current_stream()
        view = device_view(frames, self.device)
        producer = self._producer(frames.stream)
        with self._lock:
            if producer is not None:
                self.compute.wait_stream(producer)
            self._wp.copy(destination, view, stream=self.compute)
            if producer is not None:
                producer.wait_stream(self.compute)
            else:
                copied = self.compute.record_event(self._copied)
        if producer is None:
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

    def start_download(self, summary, maps, *, with_maps: bool) -> int:
        """Queue the copy of the results into host mirror ``k``; returns ``k``."""
        wp, k = self._wp, self._next_download
        self._next_download = (k + 1) % self.SLOTS
        with self._lock:
            wp.copy(self.summary_host[k], summary, stream=self.compute)
            if with_maps:
                wp.copy(self.maps_host[k], maps, stream=self.compute)
            self.compute.record_event(self._downloaded[k])
        return k

    def finish_download(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Wait for mirror ``k``'s copy; its summary and maps as NumPy views (read them before reusing ``k``)."""
        self._wp.synchronize_event(self._downloaded[k])
        return self.summary_views[k], self.maps_views[k]

    def synchronize(self) -> None:
        self._wp.synchronize_stream(self.upload_stream)
        self._wp.synchronize_stream(self.compute)

    def close(self) -> None:
        self.synchronize()
        self._copier.close()
        self._producers.clear()
        self._staging_views = self.summary_views = self.maps_views = []
