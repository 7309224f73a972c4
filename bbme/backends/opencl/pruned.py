"""The ``pruned`` OpenCL variant: exhaustive search that skips candidates which cannot win."""

from __future__ import annotations

import pyopencl as cl

from .stream import Launch, OpenCLStream, build_program


class PrunedStream(OpenCLStream):
    """Successive elimination after x264's exhaustive search (``opencl_pruned.cl``).

    ``|sum(block) - sum(candidate)|`` bounds a candidate's SAD from below, so a
    candidate whose bound cannot beat the best so far in (SAD, rank) order is
    skipped, and a SAD is abandoned once its partial sum cannot win. The sums
    come from per-block-row prefix sums of each frame, computed once per frame
    right after preprocessing and swapped with the frames by :meth:`advance`;
    a registering stream (step 3b) computes those of the registered previous
    frame again before each search. The block's motion in the previous frame
    is tried first, so that the bound is tight from the start on steady motion.
    """

    def search_work(self) -> str:
        return super().search_work() + ", those that cannot win skipped by the exact block-sum bound"

    MATCH_SOURCE = "opencl_pruned.cl"
    MATCH_KERNEL = "match_pruned"

    def allocate_extra(self):
        g = self.geometry
        size = 4 * self.batch * g.grid_height * (g.proc_width + 1)
        self.strip_sums = [self.allocate(size) for _ in range(2)]
        self.registered_strip_sums = self.allocate(size) if self.registration is not None else None

    def match_arguments(self, previous, current):
        previous_sums = self.strip_sums[previous] if self.registration is None else self.registered_strip_sums
        return (self.searched(previous), self.processed[current], previous_sums, self.strip_sums[current], self.maps)

    def _build_match(self):
        super()._build_match()
        program = build_program(self.context, self.MATCH_SOURCE, dict(self.geometry_defines(), **self.match_defines()))
        self._strip_sums = []
        for slot in (0, 1):
            kernel = cl.Kernel(program, "strip_sums")
            kernel.set_args(self.processed[slot], self.strip_sums[slot])
            self._strip_sums.append(Launch(kernel, (self.geometry.grid_height, self.batch), None))
        self._registered_sums = []
        if self.registration is not None:
            kernel = cl.Kernel(program, "strip_sums")
            kernel.set_args(self.registration.registered, self.registered_strip_sums)
            self._registered_sums.append(Launch(kernel, (self.geometry.grid_height, self.batch), None))

    def launches(self):
        return super().launches() + self._strip_sums + self._registered_sums

    def prepare_search(self):
        super().prepare_search()
        for launch in self._registered_sums:
            launch.enqueue(self.queue)

    def preprocess(self):
        super().preprocess()
        self._strip_sums[self._slot].enqueue(self.queue)

    def close(self):
        self._strip_sums = self._registered_sums = []  # the kernels hold the buffers
        super().close()
