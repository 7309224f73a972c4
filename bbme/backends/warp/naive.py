"""The ``naive`` variant: one thread per (stream, block), straight from global memory."""

from __future__ import annotations

import warnings

from .stream import WarpStream


class NaiveStream(WarpStream):
    """Exhaustive search as written in :func:`bbme.reference.block_match`, one block per thread.

    A confidence stream runs :func:`~bbme.kernels.warp_naive.match_naive_confidence` instead.
    """

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        from bbme.kernels import warp_naive

        self._match_kernel = warp_naive.match_naive_confidence if confidence else warp_naive.match_naive
        super().__init__(backend, geometry, batch, confidence=confidence)

    def _kernel_modules(self):
        return [*super()._kernel_modules(), (self._match_kernel.module, None)]

    @staticmethod
    def warn_naive_fallback(variant: str, geometry, shared_budget: int) -> None:
        """Say that ``variant``'s tiles do not fit ``shared_budget`` and the naive search runs instead."""
        warnings.warn(
            f"bbme: variant {variant!r} cannot stage S={geometry.block_size} blocks with search range "
            f"{geometry.search_range} in {shared_budget} bytes of shared memory; "
            f"running the naive search kernel instead",
            RuntimeWarning, stacklevel=5,
        )

    def _match_kernels(self) -> None:
        g = self.geometry
        self._launch_rows(self._match_kernel, g.grid_height, g.grid_width,
                          [self._previous, self._current, self._maps, g.block_size, self.reach, g.proc_width])
