"""The ``split`` variant (CPU only): the pruned search with its row-parallel work split across cores.

Warp runs a CPU launch on the calling thread alone, and releases the GIL
while the kernel runs, so launches over disjoint bands of rows from several
host threads run in parallel. This variant cuts the block rows into one band
per logical core; the calling thread runs the last band and waits for the
others. Per band, preprocessing and block sums run as one job (a band of
block rows needs only its own processed rows; for a confidence stream the
texture of its blocks too), then the block search as a second. The
reduction's tile kernels stay on the calling thread.

Warp 1.19 documents no launches from several threads, and its CPU kernels
keep one static pointer per module (see :mod:`bbme.backends.warp.device_lock`),
so the band threads are confined to what is safe there:

* each band launches only its own copies of the kernels, compiled into a
  module of its own (:mod:`bbme.kernels.warp_bands`): no two threads ever run
  kernels of one module at the same time;
* the launches are recorded once, when the stream opens
  (``wp.launch(..., record_cmd=True)``, one per band and buffer role), so a
  band thread only calls ``Launch.launch()``: no argument packing, module
  loading or tape recording off the calling thread;
* the calling thread holds the device lock throughout, so no capture or other
  stream's launch on the CPU device runs meanwhile.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

from .pruned import PrunedStream


class SplitStream(PrunedStream):
    """:class:`PrunedStream` whose row-parallel launches run as ``workers`` bands in parallel."""

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        from bbme.kernels import warp_bands

        #: Number of threads: one per logical core.
        self.workers = max(1, os.cpu_count() or 1)
        rows = geometry.grid_height
        parts = min(self.workers, rows)
        #: (first, end) block rows of each band.
        self.bands = [(rows * i // parts, rows * (i + 1) // parts) for i in range(parts)]
        self._band_kernels = [warp_bands.band_kernels(i, confidence) for i in range(parts)]
        # Threads are started once here; a frame only hands them work.
        self._pool = (ThreadPoolExecutor(max_workers=parts - 1, thread_name_prefix="bbme-warp-split")
                      if parts > 1 else None)
        super().__init__(backend, geometry, batch, confidence=confidence)
        #: Recorded launches: [slot][band] -> the band's preprocessing launches into buffer ``slot``,
        #: [cur][band] -> its search when buffer ``cur`` holds the current frame.
        self._preprocess_launches = [[self._record_preprocess(slot, band) for band in range(parts)]
                                     for slot in (0, 1)]
        self._match_launches = [[self._record_match(cur, band) for band in range(parts)] for cur in (0, 1)]

    def _kernel_modules(self):
        # The band copies replace the shared preprocessing and search kernels; the reduction stays.
        shared = {self._common.preprocess.module, self._common.texture.module, self._match_kernel.module}
        if self.registration is not None:
            # The registered frame's block sums run on the calling thread, with the shared kernels.
            shared.discard(self._common.preprocess.module)
        return [entry for entry in super()._kernel_modules() if entry[0] not in shared]

    def _load(self) -> None:
        super()._load()
        modules = [kernels.module for kernels in self._band_kernels]
        self._wp.force_load(device=self.device, modules=modules, max_workers=min(len(modules), 8))

    def _record(self, kernel, row0: int, rows: int, columns: int, inputs: list):
        return self._wp.launch(kernel, dim=(self.batch, rows, columns), inputs=[row0, *inputs],
                               device=self.device, record_cmd=True)

    def _record_preprocess(self, slot: int, band: int) -> list:
        g, kernels = self.geometry, self._band_kernels[band]
        first, end = self.bands[band]
        s, proc, sums = g.block_size, self._proc[slot], self._sums[slot]
        # The last band also takes the processed rows below the block grid.
        y0, y1 = first * s, (end * s if end < g.grid_height else g.proc_height)
        # lanes = 1: one CPU thread per row (see WarpStream._launch_strided).
        launches = [
            self._record(kernels.preprocess, y0, y1 - y0, 1, [self._inputs[slot], proc, g.channels, g.scale, 1]),
            self._record(kernels.column_sums, first, end - first, 1, [proc, self._columns, s, 1]),
            self._record(kernels.window_sums, first, end - first, 1, [self._columns, sums, s, 1]),
        ]
        if self.confidence:
            launches.append(self._record(kernels.texture, first, end - first, 1, [proc, self._maps, s, 1]))
        return launches

    def _record_match(self, cur: int, band: int):
        first, end = self.bands[band]
        return self._record(self._band_kernels[band].match_pruned, first, end - first, self.geometry.grid_width,
                            self._match_inputs(cur))

    def _in_bands(self, job) -> None:
        """Run ``job(band)`` for every band, in parallel; the last on this thread."""
        last = len(self.bands) - 1
        if self._pool is None:
            job(last)
            return
        pending = [self._pool.submit(job, band) for band in range(last)]
        try:
            job(last)
        finally:
            for done in pending:
                done.result()

    def _preprocess_kernels(self, slot: int) -> None:
        launches = self._preprocess_launches[slot]

        def band(index: int) -> None:
            for launch in launches[index]:
                launch.launch()

        self._in_bands(band)

    def _match_kernels(self) -> None:
        launches = self._match_launches[self._cur]
        self._in_bands(lambda index: launches[index].launch())

    def _release(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        self._preprocess_launches = self._match_launches = []
        super()._release()
