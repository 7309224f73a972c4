"""The ``tiled`` variant: block rows and search strip staged in shared memory (Warp tiles)."""

from __future__ import annotations

from .naive import NaiveStream


class TiledStream(NaiveStream):
    """Each thread block stages its blocks' rows and their search strip in shared tiles once.

    See :mod:`bbme.kernels.warp_tiled`. A geometry whose tiles cannot fit in
    shared memory even for a single block (very large S with a wide search)
    runs the naive kernel instead, with a warning.
    """

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        from bbme.kernels import warp_tiled

        g = geometry
        reach = min(g.search_range, g.proc_width - g.block_size)
        self._layout = warp_tiled.tile_layout(g.block_size, reach, g.proc_width, g.grid_width)
        if self._layout is None:
            self.warn_naive_fallback("tiled", g, warp_tiled.SHARED_BUDGET)
            self._tiled_kernel = None
        else:
            chunk, strip = self._layout
            self._tiled_kernel = warp_tiled.match_tiled_kernel(g.block_size, chunk, strip, confidence)
        super().__init__(backend, geometry, batch, confidence=confidence)

    @property
    def _tile_threads(self) -> int:
        chunk = self._layout[0]
        return 32 if chunk <= 32 else 64

    def _kernel_modules(self):
        modules = super()._kernel_modules()
        if self._tiled_kernel is not None:
            modules.append((self._tiled_kernel.module, self._tile_threads))
        return modules

    def _match_kernels(self) -> None:
        if self._tiled_kernel is None:
            super()._match_kernels()
            return
        g = self.geometry
        chunk = self._layout[0]
        parts = -(-g.grid_width // chunk)
        self._wp.launch_tiled(
            self._tiled_kernel, dim=(self.batch, g.grid_height, parts),
            inputs=[self._previous, self._current, self._maps, g.block_size, self.reach, g.proc_width,
                    g.grid_width],
            block_dim=self._threads(self._tile_threads), device=self.device,
        )
