"""The ``cpu`` OpenCL variant: SIMD across candidates, shaped for CPU devices such as PoCL."""

from __future__ import annotations

from .stream import OpenCLStream, fit_local_size, round_up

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
    register), larger ones in 32-bit lanes. The previous frame is padded so
    that every vector load stays inside its buffer.
    """

    MATCH_SOURCE = "opencl_cpu.cl"
    MATCH_KERNEL = "match_cpu"
    BLOCKS_PER_ITEM = 1
    LOCAL_WIDTH = 8

    def _vectors(self) -> tuple[int, int]:
        """(CHUNK, CHUNKS): candidate vectors per pass and passes."""
        vectors = -(-(2 * self.search_extent + 1) // 16)
        chunks = -(-vectors // MAX_CHUNK)
        return -(-vectors // chunks), chunks

    def frame_padding(self):
        chunk, chunks = self._vectors()
        # Loads reach from x0 - E to x0 - E + 16 * chunk * chunks - 1 + (S - 1).
        return round_up(self.search_extent, 16), 16 * chunk * chunks - self.search_extent

    def match_defines(self):
        chunk, chunks = self._vectors()
        defines = {"CHUNK": chunk, "CHUNKS": chunks, "BLOCKS_PER_ITEM": self.BLOCKS_PER_ITEM}
        if not self.is_gpu:
            defines["UNALIGNED_VECTOR_LOADS"] = 1
        return defines

    def match_global_size(self):
        g = self.geometry
        return -(-g.grid_width // self.BLOCKS_PER_ITEM), g.grid_height, self.batch

    def match_local_size(self):
        return fit_local_size(self.device, (self.LOCAL_WIDTH, 1, 1))
