"""The ``tiled`` OpenCL variant: tiles of a block row staged in local memory (the GPU default)."""

from __future__ import annotations

import pyopencl as cl

from .stream import OpenCLStream, build_program

#: Work-items per block at most: one per candidate up to a warp's width.
MAX_LANES = 32


def _power_of_two_at_most(value: int) -> int:
    power = 1
    while power * 2 <= value:
        power *= 2
    return power


class TiledStream(OpenCLStream):
    """One work-group per tile of blocks of a block row (``opencl_tiled.cl``).

    The group copies the tile's current rows and the previous frame's search
    strip (the tile widened by the search range on both sides) into local
    memory once, then ``LANES`` work-items per block share out its candidates
    and reduce to the winner in local memory. Rows are staged in chunks when a
    whole block row of the strip does not fit the device's local memory.
    """

    MATCH_SOURCE = "opencl_tiled.cl"
    MATCH_KERNEL = "match_tiled"
    #: Work-items per work-group to aim for.
    GROUP_TARGET = {"gpu": 256, "cpu": 64}
    #: Bytes of local memory the staged rows may take; None derives it from the device.
    LOCAL_MEMORY_BUDGET: int | None = None

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        self._group_limit = None
        super().__init__(backend, geometry, batch, confidence=confidence)

    def _tiling(self) -> dict[str, int]:
        g, device = self.geometry, self.device
        candidates = 2 * self.search_extent + 1
        limit = min(device.max_work_group_size, device.max_work_item_sizes[0],
                    self._group_limit or device.max_work_group_size,
                    self.GROUP_TARGET["gpu" if self.is_gpu else "cpu"])
        # Lanes: the smallest power of two covering the candidates, within the limits.
        lanes = min(_power_of_two_at_most(max(1, limit)), MAX_LANES, _power_of_two_at_most(2 * candidates - 1))
        per_lane = -(-candidates // lanes)
        tile_blocks = max(1, min(g.grid_width, limit // lanes))
        # Leave a GPU room for two resident groups; PoCL's local memory is ordinary memory.
        budget = (device.local_mem_size // 2 if self.is_gpu else device.local_mem_size) - 8 * lanes * tile_blocks - 64
        if self.LOCAL_MEMORY_BUDGET is not None:
            budget = min(budget, self.LOCAL_MEMORY_BUDGET)
        while True:
            tile_w = tile_blocks * g.block_size
            per_row = tile_w + tile_w + 2 * self.search_extent
            chunk_rows = min(g.block_size, budget // per_row)
            if chunk_rows == g.block_size or tile_blocks == 1:
                break
            tile_blocks = max(1, tile_blocks // 2)
        if chunk_rows < 1:
            raise ValueError(
                f"variant 'tiled' cannot stage one row of the search strip ({per_row} bytes for "
                f"proc_width={g.proc_width}, block_size={g.block_size}, search_range={g.search_range}) in "
                f"the {device.local_mem_size} bytes of local memory of {self.backend.name}; "
                "use variant 'cpu' or 'naive'"
            )
        return {"TILE_BLOCKS": tile_blocks, "LANES": lanes, "PER_LANE": per_lane, "CHUNK_ROWS": chunk_rows}

    def match_defines(self):
        return self._tiling()

    def match_local_size(self):
        t = self._tiling()
        return t["TILE_BLOCKS"] * t["LANES"], 1, 1

    def match_global_size(self):
        g, t = self.geometry, self._tiling()
        tiles = -(-g.grid_width // t["TILE_BLOCKS"])
        return tiles * t["TILE_BLOCKS"] * t["LANES"], g.grid_height, self.batch

    def _build_match(self):
        # A device may run this kernel only in smaller groups than it allows in general
        # (registers): shrink the group to what the built kernel accepts.
        while True:
            group = self.match_local_size()[0]
            program = build_program(self.context, self.MATCH_SOURCE, dict(self.geometry_defines(), **self.match_defines()))
            allowed = cl.Kernel(program, self.MATCH_KERNEL).get_work_group_info(
                cl.kernel_work_group_info.WORK_GROUP_SIZE, self.device)
            if allowed >= group or group == 1:
                break
            self._group_limit = allowed
        super()._build_match()
