"""The ``split`` variant (CPU only): the pruned search with its row-parallel work split across cores.

Warp runs a CPU launch on the calling thread alone, but releases the GIL
while the kernel runs, so launches over disjoint bands of rows from several
host threads run in parallel. This variant cuts the block rows into one band
per logical core; the calling thread runs the last band and waits for the
others. Per band, preprocessing and block sums run as one job (a band of
block rows needs only its own processed rows; for a confidence stream the
texture of its blocks too), then the block search as a second. The reduction's tile kernels stay on the calling thread: Warp's CPU
tile storage is one static buffer, not one per thread.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

from .pruned import PrunedStream


class SplitStream(PrunedStream):
    """:class:`PrunedStream` whose row-parallel launches run as ``workers`` bands in parallel."""

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        #: Number of bands: one per logical core.
        self.workers = max(1, os.cpu_count() or 1)
        # Threads are started once here; a frame only hands them work.
        self._pool = (ThreadPoolExecutor(max_workers=self.workers - 1, thread_name_prefix="bbme-warp-split")
                      if self.workers > 1 else None)
        super().__init__(backend, geometry, batch, confidence=confidence)
        rows = geometry.grid_height
        parts = min(self.workers, rows)
        #: (first, end) block rows of each band.
        self.bands = [(rows * i // parts, rows * (i + 1) // parts) for i in range(parts)]

    def _band(self, kernel, row0: int, rows: int, columns: int, inputs: list) -> None:
        self._wp.launch(kernel, dim=(self.batch, rows, columns), inputs=[row0, *inputs], device=self.device)

    def _in_bands(self, job) -> None:
        """Run ``job(first, end)`` for every band, in parallel; the last on this thread."""
        if self._pool is None or len(self.bands) == 1:
            for first, end in self.bands:
                job(first, end)
            return
        pending = [self._pool.submit(job, first, end) for first, end in self.bands[:-1]]
        try:
            job(*self.bands[-1])
        finally:
            for done in pending:
                done.result()

    def _preprocess_kernels(self, slot: int) -> None:
        g, common = self.geometry, self._common
        s, proc, sums = g.block_size, self._proc[slot], self._sums[slot]

        def band(first: int, end: int) -> None:
            # The last band also takes the processed rows below the block grid.
            y0, y1 = first * s, (end * s if end < g.grid_height else g.proc_height)
            # lanes = 1: one CPU thread per row (see WarpStream._launch_strided).
            self._band(common.preprocess, y0, y1 - y0, 1, [self._frames, proc, g.channels, g.scale, 1])
            self._band(common.column_sums, first, end - first, 1, [proc, self._columns, s, 1])
            self._band(common.window_sums, first, end - first, 1, [self._columns, sums, s, 1])
            if self.confidence:
                self._band(common.texture, first, end - first, 1, [proc, self._maps, s, 1])

        self._in_bands(band)

    def _match_kernels(self) -> None:
        inputs, columns = self._match_inputs(), self.geometry.grid_width
        self._in_bands(lambda first, end: self._band(self._match_kernel, first, end - first, columns, inputs))

    def _release(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        super()._release()
