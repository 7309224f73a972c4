"""Step 3b on a Warp device: the previous frame moved vertically onto the current one before the search.

One :class:`Registration` serves a stream whose geometry has a
``vertical_range``; every variant then reads :attr:`Registration.registered`
as its previous frame (:mod:`bbme.kernels.warp_register` holds the kernels).
"""

from __future__ import annotations

__all__ = ["Registration"]


class Registration:
    """The buffers and launches of step 3b for ``stream`` (a :class:`~bbme.backends.warp.stream.WarpStream`).

    Device buffers, in the stream's tables (so its memory count holds them)::

        row_sums0, row_sums1  (batch, rows) int32     previous and current frame's row sums
        shifts                (batch,) int32          the rows each stream's previous frame moves by
        registered            (batch, PH, PW) uint8   the previous frame as the search reads it

    Both frames' row sums are taken at each search, so that the launches of a
    search depend only on which buffer holds the current frame (what the
    ``graph`` variant captures, twice).
    """

    def __init__(self, stream):
        from bbme.kernels import warp_register

        g, wp = stream.geometry, stream._wp
        self._kernels = warp_register
        self._stream = stream
        self.sums = [stream._device_array(f"row_sums{i}", (stream.batch, g.searched_rows), wp.int32)
                     for i in range(2)]
        self.shifts = stream._device_array("shifts", (stream.batch,), wp.int32)
        self.registered = stream._device_array("registered", (stream.batch, g.proc_height, g.proc_width), wp.uint8)

    def modules(self) -> list[tuple[object, int | None]]:
        """The Warp module to load when the stream opens."""
        return [(self._kernels.row_sums.module, None)]

    def launch(self, cur: int) -> None:
        """Enqueue the registration of the previous frame onto the current one, in buffer ``cur``."""
        s, k = self._stream, self._kernels
        g = s.geometry
        rows = g.searched_rows
        previous = s._proc[1 - cur]
        for frame, sums in ((previous, self.sums[0]), (s._proc[cur], self.sums[1])):
            s._launch_rows(k.row_sums, rows, 1, [frame, sums, 1])
        s._wp.launch(k.vertical_shift, dim=(s.batch,), inputs=[self.sums[0], self.sums[1], self.shifts,
                                                               g.vertical_range], device=s.device)
        s._launch_strided(k.register_rows, rows, g.proc_width, [previous, self.shifts, self.registered, rows])
