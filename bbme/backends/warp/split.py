"""The ``split`` variant (CPU only): the pruned search with every row-parallel launch split across cores.

Warp runs a CPU launch on the calling thread alone, but releases the GIL
while the kernel runs, so launches of disjoint bands of rows from several
host threads run in parallel. This variant splits each row-parallel launch
(preprocess, block sums, block search) into one band per logical core; the
calling thread runs the last band and waits for the others. The reduction's
tile kernels stay on the calling thread: Warp's CPU tile storage is one
static buffer per module, not per thread.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

from .pruned import PrunedStream


class SplitStream(PrunedStream):
    """:class:`PrunedStream` whose row launches run as ``workers`` bands in parallel."""

    def __init__(self, backend, geometry, batch=1):
        #: Number of bands per launch: one per logical core.
        self.workers = max(1, os.cpu_count() or 1)
        # Threads are started once here; a frame only hands them work.
        self._pool = (ThreadPoolExecutor(max_workers=self.workers - 1, thread_name_prefix="bbme-warp-split")
                      if self.workers > 1 else None)
        super().__init__(backend, geometry, batch)

    def _band(self, kernel, row0: int, rows: int, columns: int, inputs: list) -> None:
        self._wp.launch(kernel, dim=(self.batch, rows, columns), inputs=[row0, *inputs], device=self.device)

    def _launch_rows(self, kernel, rows: int, columns: int, inputs: list) -> None:
        parts = min(self.workers, rows)
        if parts <= 1 or self._pool is None:
            super()._launch_rows(kernel, rows, columns, inputs)
            return
        bounds = [rows * i // parts for i in range(parts + 1)]
        pending = [self._pool.submit(self._band, kernel, bounds[i], bounds[i + 1] - bounds[i], columns, inputs)
                   for i in range(parts - 1)]
        try:
            self._band(kernel, bounds[-2], bounds[-1] - bounds[-2], columns, inputs)
        finally:
            for job in pending:
                job.result()

    def _release(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        super()._release()
