"""The ``pruned`` variant: exhaustive search with x264-style exact pruning by block sums."""

from __future__ import annotations

from .stream import WarpStream


class PrunedStream(WarpStream):
    """Skips candidates whose block-sum bound cannot beat the best SAD (see :mod:`bbme.kernels.warp_pruned`).

    Besides the base buffers it keeps, per processed-frame buffer, the sums
    of every S x S window along each block row ((batch, grid_h, PW - S + 1)
    int32), computed when the frame is preprocessed and swapped with it by
    :meth:`advance`, plus one (batch, grid_h, PW) int32 scratch of column sums;
    a registering stream (step 3b) computes the sums of the registered previous
    frame again before each search, into one more such array.
    A confidence stream runs :func:`~bbme.kernels.warp_pruned.match_pruned_confidence`.
    """

    def search_work(self) -> str:
        return super().search_work() + ", those that cannot win skipped by the exact block-sum bound"

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        from bbme.kernels import warp_pruned

        self._match_kernel = warp_pruned.match_pruned_confidence if confidence else warp_pruned.match_pruned
        super().__init__(backend, geometry, batch, confidence=confidence)

    def _allocate(self) -> None:
        g, wp = self.geometry, self._wp
        windows = g.proc_width - g.block_size + 1
        self._columns = self._device_array("column_sums", (self.batch, g.grid_height, g.proc_width), wp.int32)
        self._sums = [self._device_array(f"window_sums{i}", (self.batch, g.grid_height, windows), wp.int32)
                      for i in range(2)]
        self._registered_sums = (None if self.registration is None else
                                 self._device_array("registered_window_sums", (self.batch, g.grid_height, windows),
                                                    wp.int32))

    def _kernel_modules(self):
        return [*super()._kernel_modules(), (self._match_kernel.module, None)]

    def _preprocess_kernels(self, slot: int) -> None:
        super()._preprocess_kernels(slot)
        self._window_sums(self._proc[slot], self._sums[slot])

    def _window_sums(self, frame, sums) -> None:
        g, common = self.geometry, self._common
        self._launch_strided(common.column_sums, g.grid_height, g.proc_width, [frame, self._columns, g.block_size])
        self._launch_strided(common.window_sums, g.grid_height, g.proc_width - g.block_size + 1,
                             [self._columns, sums, g.block_size])

    def _register_kernels(self) -> None:
        super()._register_kernels()
        self._window_sums(self.registration.registered, self._registered_sums)

    def _match_inputs(self, cur: int | None = None) -> list:
        """The search's inputs when buffer ``cur`` (default: the current one) holds the current frame."""
        g = self.geometry
        cur = self._cur if cur is None else cur
        if self.registration is None:
            previous, previous_sums = self._proc[1 - cur], self._sums[1 - cur]
        else:
            previous, previous_sums = self.registration.registered, self._registered_sums
        return [previous, self._proc[cur], previous_sums, self._sums[cur],
                self._maps, g.block_size, self.reach, g.proc_width]

    def _match_kernels(self) -> None:
        g = self.geometry
        self._launch_rows(self._match_kernel, g.grid_height, g.grid_width, self._match_inputs())
