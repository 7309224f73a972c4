"""The ``cpu`` OpenCL variant: SIMD across candidates, shaped for CPU devices such as PoCL."""

from __future__ import annotations

import pyopencl as cl

from .stream import Launch, OpenCLStream, build_program, fit_local_size, round_up

#: Candidate vectors (of 16) kept in registers per pass over a block: 8 x 256-bit sums fit the
#: 16 AVX2 registers with room for the loads.
MAX_CHUNK = 8


class CpuStream(OpenCLStream):
    """16 candidate offsets per ``uchar16`` vector (``opencl_cpu.cl``).

    Each work-item searches ``BLOCKS_PER_ITEM`` adjacent blocks of one block
    row; for every pixel of a block it broadcasts the current pixel and
    subtracts it from 16 consecutive previous-frame pixels, one per candidate,
    so the per-candidate SADs build up in vector lanes with no horizontal sums.
    Blocks up to 16 x 16 accumulate in 16-bit lanes (twice the lanes per
    register), larger ones in 32-bit lanes. For blocks of 8 or 16, the few
    candidates that would leave the last vector mostly empty are searched
    one at a time with the block's rows as vectors instead (see
    :meth:`_layout`). The previous frame is padded so that every vector load
    stays inside its buffer.

    On CPU devices :meth:`run` does steps 1-4 of a frame in one launch
    (``frame_cpu``: each work-item preprocesses the rows of its block row,
    then searches them), which saves a wake-up of the device's threads per
    frame; the steps called one by one launch the separate kernels. A
    registering stream (step 3b) reads the previous frame's rows at the
    shift itself (no moved copy) and, since the shift needs the whole current
    frame first, runs a frame in four launches on CPU devices: the rows'
    preprocessing, texture and sums (``frame_rows_cpu``), the shift, the
    search, the reduction.
    """

    MATCH_SOURCE = "opencl_cpu.cl"
    MATCH_KERNEL = "match_cpu"
    READS_SHIFTED_ROWS = True
    BLOCKS_PER_ITEM = 1
    LOCAL_WIDTH = 8

    def _layout(self) -> tuple[int, int, int]:
        """(CHUNK, CHUNKS, ROW_CANDIDATES): candidate vectors per pass, passes, and the candidates
        after the vectors that are searched one at a time with rows as vectors.

        A candidate vector costs S * S vector steps, a candidate searched with the block's rows
        as vectors S of them; so where S is 8 or 16 the last ``(2R + 1) % 16 < S`` candidates
        go row by row instead of taking a mostly empty vector.
        """
        g = self.geometry
        candidates = 2 * self.search_extent + 1
        left_over = candidates % 16
        by_rows = g.block_size in (8, 16) and 0 < left_over < g.block_size
        vectors = candidates // 16 if by_rows else -(-candidates // 16)
        if vectors == 0:
            return 1, 0, candidates
        chunks = -(-vectors // MAX_CHUNK)
        chunk = -(-vectors // chunks)
        return chunk, chunks, max(0, candidates - 16 * chunk * chunks)

    def frame_padding(self):
        chunk, chunks, rows = self._layout()
        extent = self.search_extent
        # Vector loads reach from x0 - E to x0 - E + 16 * chunk * chunks - 1 + (S - 1); the rows of
        # the last candidate searched by rows to x0 + E + S - 1, with x0 + S <= PROC_W.
        right = max(16 * chunk * chunks - extent, extent if rows else 0, 0)
        return round_up(extent, 16), right

    def match_defines(self):
        chunk, chunks, rows = self._layout()
        defines = {"CHUNK": chunk, "CHUNKS": chunks, "ROW_CANDIDATES": rows, "BLOCKS_PER_ITEM": self.BLOCKS_PER_ITEM}
        if self.registration is not None:
            defines["VERTICAL_RANGE"] = self.geometry.vertical_range
        if not self.is_gpu:
            defines["UNALIGNED_VECTOR_LOADS"] = 1
        return defines

    def match_arguments(self, previous, current):
        arguments = super().match_arguments(previous, current)
        return arguments if self.registration is None else (*arguments, self.registration.shifts)

    def match_global_size(self):
        g = self.geometry
        return -(-g.grid_width // self.BLOCKS_PER_ITEM), g.grid_height, self.batch

    def match_local_size(self):
        return fit_local_size(self.device, (self.LOCAL_WIDTH, 1, 1))

    def _build_match(self):
        super()._build_match()
        self._whole_frame = []
        if self.is_gpu:
            return  # one work-item per block row leaves a GPU idle: the steps run separately there
        program = build_program(self.context, self.MATCH_SOURCE, dict(self.geometry_defines(), **self.match_defines()))
        for current in (0, 1):
            if self.registration is None:
                kernel = cl.Kernel(program, "frame_cpu")
                kernel.set_args(self.frames_buffer, self.processed[1 - current], self.processed[current], self.maps)
            else:
                kernel = cl.Kernel(program, "frame_rows_cpu")
                kernel.set_args(self.frames_buffer, self.processed[current], self.maps,
                                self.registration.row_sums[current])
            self._whole_frame.append(Launch(kernel, (self.geometry.grid_height, self.batch), (1, 1)))

    def launches(self):
        return super().launches() + self._whole_frame

    def run(self, frames, *, maps=True):
        """As :meth:`Stream.run`, with steps 1-4 of a primed frame in one launch on CPU devices
        (a registering stream's in three: rows, shift, search)."""
        if not self._whole_frame or not self.primed:
            return super().run(frames, maps=maps)
        self.upload(frames)
        self._whole_frame[self._slot].enqueue(self.queue)
        if self.registration is not None:
            self.match()
        self.reduce()
        outputs = self.download(maps)
        self.advance()
        return outputs

    def close(self):
        self._whole_frame = []  # the kernels hold the buffers
        super().close()
