"""The copies of an OpenCL stream beyond its synchronous steps: pyopencl arrays in, and overlapped frames.

* :func:`copy_array` copies a ``pyopencl.array.Array`` into the stream's input
  buffer on the device (a rectangular copy for pitched rows), after every
  command queued on the array's own queue (a marker, not a ``finish``); that
  queue then waits for the copy (a barrier), so the producer may write the
  next frame into the same array at once.
* :class:`OverlappedCopies` serves :meth:`OpenCLStream.submit`: host frames are
  copied into one of two host staging buffers (pinned, mapped
  ``ALLOC_HOST_PTR`` buffers on a GPU) and written to the input buffer on an
  upload queue of the stream's own, which waits only for the previous frame's
  preprocessing (the last reader of the input buffer), so the write overlaps
  the previous frame's search. Results are read into one of two sets of host
  arrays, so one frame's results can be read while the next frame's arrive.
  On a CPU device this is exact but no faster (one more host copy).
"""

from __future__ import annotations

import numpy as np
import pyopencl as cl

from ...frames import Frames

__all__ = ["copy_array", "OverlappedCopies"]


def copy_array(queue: cl.CommandQueue, destination: cl.Buffer, frames: Frames) -> cl.Event:
    """Queue the copy of pyopencl-array ``frames`` (batch-leading) into ``destination``, in the producer's order."""
    array = frames.source
    producer = array.queue
    wait = list(array.events)
    foreign = producer is not None and producer.int_ptr != queue.int_ptr
    if foreign:
        wait.append(cl.enqueue_marker(producer))
        producer.flush()
    (batch, height, width, channels), (frame_step, pitch, _, _) = frames.layout4()
    row_bytes = width * channels
    if frames.contiguous:
        done = cl.enqueue_copy(queue, destination, array.base_data, src_offset=array.offset,
                               byte_count=batch * height * row_bytes, wait_for=wait or None)
    else:
        slice_pitch = frame_step if batch > 1 else height * pitch
        z, rest = divmod(array.offset, slice_pitch)
        y, x = divmod(rest, pitch)
        done = cl.enqueue_copy(queue, destination, array.base_data, src_origin=(x, y, z), dst_origin=(0, 0, 0),
                               region=(row_bytes, height, batch), src_pitches=(pitch, slice_pitch),
                               dst_pitches=(row_bytes, height * row_bytes), wait_for=wait or None)
    if foreign:
        cl.enqueue_barrier(producer, wait_for=[done])
        producer.flush()
    return done


class OverlappedCopies:
    """Double-buffered host staging and result arrays, and an upload queue, for one OpenCL stream.

    Parameters
    ----------
    stream : OpenCLStream
        Whose context, device, queue, input buffer and result buffers are used.
    """

    SLOTS = 2
    #: Pinned (mapped ``ALLOC_HOST_PTR``) host arrays: None means on GPUs only; True forces them (tests).
    PINNED: bool | None = None

    def __init__(self, stream):
        self.stream = stream
        self.queue = stream.queue
        self.upload_queue = cl.CommandQueue(stream.context, stream.device)
        g, batch = stream.geometry, stream.batch
        frame_shape = (batch, *g.frame_shape)
        self._mapped: list[tuple[cl.Buffer, np.ndarray]] = []  # pinned buffers and their mapped views
        pinned = stream.is_gpu if self.PINNED is None else self.PINNED
        self.staging = [self._host(frame_shape, np.uint8, pinned) for _ in range(self.SLOTS)]
        self.small = [self._host(stream._host["small"].shape, np.int32, pinned) for _ in range(self.SLOTS)]
        self.maps = [self._host(stream._host["maps"].shape, np.int32, pinned) for _ in range(self.SLOTS)]
        self._written: list[cl.Event | None] = [None] * self.SLOTS
        self._next_upload = 0
        self._next_download = 0
        self._input_free: cl.Event | None = None  # marker after the last preprocessing

    def _host(self, shape, dtype, pinned: bool) -> np.ndarray:
        if not pinned:
            return np.zeros(shape, dtype)
        nbytes = max(1, int(np.prod(shape)) * np.dtype(dtype).itemsize)
        buffer = cl.Buffer(self.stream.context, cl.mem_flags.READ_WRITE | cl.mem_flags.ALLOC_HOST_PTR, nbytes)
        view, _ = cl.enqueue_map_buffer(self.queue, buffer, cl.map_flags.READ | cl.map_flags.WRITE, 0, shape, dtype)
        self._mapped.append((buffer, view))
        return view

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in self.staging + self.small + self.maps)

    def upload(self, frames: np.ndarray) -> None:
        """Queue the write of host ``frames`` into the input buffer; the compute queue waits for it."""
        k = self._next_upload
        self._next_upload = (k + 1) % self.SLOTS
        if self._written[k] is not None:
            self._written[k].wait()  # staging k is read by its write of two frames ago
        np.copyto(self.staging[k], frames)
        wait = [self._input_free] if self._input_free is not None else None
        written = cl.enqueue_copy(self.upload_queue, self.stream.frames_buffer, self.staging[k], is_blocking=False,
                                  wait_for=wait)
        self.upload_queue.flush()
        self._written[k] = written
        cl.enqueue_barrier(self.queue, wait_for=[written])

    def input_consumed(self) -> None:
        """Mark, after the frame's preprocessing is queued, that the input buffer is free once it has run."""
        self._input_free = cl.enqueue_marker(self.queue)

    def start_download(self, *, with_maps: bool) -> tuple[int, list[cl.Event]]:
        k = self._next_download
        self._next_download = (k + 1) % self.SLOTS
        events = [cl.enqueue_copy(self.queue, self.small[k], self.stream.small, is_blocking=False)]
        if with_maps:
            events.append(cl.enqueue_copy(self.queue, self.maps[k], self.stream.maps, is_blocking=False))
        self.queue.flush()
        return k, events

    def finish_download(self, k: int, events: list[cl.Event]) -> dict[str, np.ndarray]:
        cl.wait_for_events(events)
        return {"small": self.small[k], "maps": self.maps[k]}

    def close(self) -> None:
        self.upload_queue.finish()
        self.queue.finish()
        self.staging = self.small = self.maps = []
        for buffer, view in self._mapped:
            view.base.release(self.queue)  # unmap before the buffer goes
            buffer.release()
        self._mapped.clear()
        self.queue.finish()
        self._written = [None] * self.SLOTS
        self._input_free = None
