"""The ``candidates`` variant: a block's candidate offsets shared out over the lanes of a thread block."""

from __future__ import annotations

from ...params import check_int
from .naive import NaiveStream


class CandidatesStream(NaiveStream):
    """Each thread block stages a few blocks and their search strip, and its lanes split the candidates.

    See :mod:`bbme.kernels.warp_candidates`. The other variants give a GPU one
    thread per block (tens of thousands of threads for a whole frame); this
    one gives it a thread per few candidates of a block, enough to fill the
    device. Lanes per thread block are honoured on CUDA, and on the CPU where
    Warp's cooperative CPU blocks (``warp.config.enable_cpu_blocks``) are
    enabled; otherwise the CPU runs one lane per thread block, which loops
    over the tasks. A geometry whose tiles cannot fit in shared memory even
    for a single block (very large S with a wide search) runs the naive
    kernel instead, with a warning. A confidence stream's layout keeps every
    candidate's key in shared memory for the runner-up's second reduction.
    """

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        import warp as wp

        from bbme.kernels import warp_candidates

        batch = check_int("batch", batch, minimum=1)  # before the layout uses it
        g = geometry
        reach = min(g.search_range, g.proc_width - g.block_size)
        device = backend.device
        cooperative = bool(device.is_cuda) or bool(getattr(wp.config, "enable_cpu_blocks", False))
        self._candidates_layout = warp_candidates.candidate_layout(
            g.block_size, reach, g.proc_width, g.grid_width, cooperative=cooperative,
            rows=batch * g.grid_height, multiprocessors=max(1, getattr(device, "sm_count", 0) or 1),
            confidence=confidence)
        if self._candidates_layout is None:
            self.warn_naive_fallback("candidates", g, warp_candidates.SHARED_BUDGET)
            self._candidates_kernel = None
        else:
            self._candidates_kernel = warp_candidates.match_candidates_kernel(g.block_size, self._candidates_layout)
        super().__init__(backend, geometry, batch, confidence=confidence)

    def _kernel_modules(self):
        modules = super()._kernel_modules()
        if self._candidates_kernel is None:
            return modules
        # The naive kernel runs only as the fallback.
        return [entry for entry in modules if entry[0] is not self._match_kernel.module]

    def _load(self) -> None:
        super()._load()
        if self._candidates_kernel is not None:
            # Loaded with the layout's block size as it is, on the CPU too: the
            # layout was chosen for the lanes this device runs per thread block.
            self._wp.load_module(self._candidates_kernel.module, device=self.device,
                                 block_dim=self._candidates_layout.threads)

    def _match_kernels(self) -> None:
        if self._candidates_kernel is None:
            super()._match_kernels()
            return
        g, layout = self.geometry, self._candidates_layout
        parts = -(-g.grid_width // layout.chunk)
        self._wp.launch_tiled(
            self._candidates_kernel, dim=(self.batch, g.grid_height, parts),
            inputs=[self._previous, self._current, self._maps, g.block_size, self.reach, g.proc_width,
                    g.grid_width],
            block_dim=layout.threads, device=self.device,
        )
