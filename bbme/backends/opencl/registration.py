"""Step 3b on an OpenCL device: the previous frame moved vertically onto the current one before the search.

One :class:`Registration` serves a stream whose geometry has a
``vertical_range``; a match variant reads :attr:`Registration.registered` as
its previous frame, or, where its kernels read the previous rows at the shift
themselves (``READS_SHIFTED_ROWS``, the ``cpu`` variant), the shift alone
(``opencl_register.cl`` holds the kernels).
"""

from __future__ import annotations

import pyopencl as cl

from .stream import Launch, build_program

__all__ = ["Registration"]

SOURCE = "opencl_register.cl"


class Registration:
    """The buffers and launches of step 3b for ``stream`` (an :class:`~bbme.backends.opencl.stream.OpenCLStream`).

    Device buffers, allocated through the stream (so its memory count holds them):

    * ``row_sums[0..1]``: (batch, rows) int32 per processed-frame buffer, written right after
      that buffer's preprocessing, so the previous frame's are there when the current one's are;
    * ``shifts``: (batch,) int32, the rows each stream's previous frame moves by;
    * ``registered``: (batch, PROC_H, PITCH) uint8, the previous frame as the search reads it
      (``None`` for a stream that ``READS_SHIFTED_ROWS``).
    """

    def __init__(self, stream):
        g = stream.geometry
        batch, rows = stream.batch, g.searched_rows
        self.row_sums = [stream.allocate(4 * batch * rows) for _ in range(2)]
        self.shifts = stream.allocate(4 * batch)
        moved_copy = not stream.READS_SHIFTED_ROWS
        self.registered = stream.allocate(batch * g.proc_height * stream.pitch) if moved_copy else None
        program = build_program(stream.context, SOURCE,
                                dict(stream.geometry_defines(), VERTICAL_RANGE=g.vertical_range))

        def launch(name, args, global_size):
            kernel = cl.Kernel(program, name)
            kernel.set_args(*args)
            return Launch(kernel, global_size, None)

        rows_global = (rows, batch)
        self._sums = [launch("row_sums", (stream.processed[slot], self.row_sums[slot]), rows_global)
                      for slot in (0, 1)]
        self._register = [
            [launch("vertical_shift", (self.row_sums[1 - slot], self.row_sums[slot], self.shifts), (batch,))]
            + ([launch("register_rows", (stream.processed[1 - slot], self.shifts, self.registered), rows_global)]
               if moved_copy else [])
            for slot in (0, 1)]

    def launches(self) -> list[Launch]:
        return self._sums + [launch for slot_launches in self._register for launch in slot_launches]

    def after_preprocess(self, queue: cl.CommandQueue, slot: int) -> None:
        """The row sums of the frame just preprocessed into buffer ``slot``."""
        self._sums[slot].enqueue(queue)

    def before_search(self, queue: cl.CommandQueue, slot: int) -> None:
        """The shift of the previous frame onto the current one (in buffer ``slot``), and the moved copy."""
        for launch in self._register[slot]:
            launch.enqueue(queue)
