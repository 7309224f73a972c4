"""Warp kernels of steps 5-8: magnitude image, histogram, threshold, mask, projection.

The small per-stream results live in one int32 *summary* row per stream so a
single copy brings them back::

    [threshold, projection (grid_w), column_top (grid_w), column_bottom (grid_w), histogram (bins), padding]

The histogram row starts at ``hist_offset = 1 + 3 * grid_w``; it is padded to a
power of two :func:`histogram_width` so one compiled kernel serves every
search range up to that width. The grid-shaped maps are planes of one
(batch, 4, grid_h, grid_w) int32 array: motion, cost, mask, motion image.

Two passes, because the threshold needs the whole histogram:

1. :func:`reduce_rows_kernel`, one thread block per block row: magnitude
   image, and the row's histogram counted in shared memory, then added to the
   stream's histogram with one atomic add per bin.
2. :func:`reduce_columns`, one thread block per block column: the threshold
   (lowest peak bin of the finished histogram), the column's mask, and its
   count, top and bottom reduced across the block's threads and written once.
"""

from __future__ import annotations

from functools import lru_cache

import warp as wp


def histogram_width(bins: int) -> int:
    """Compiled histogram tile width for ``bins`` bins: a power of two, at least 32."""
    width = 32
    while width < bins:
        width *= 2
    return width


def summary_width(grid_w: int, bins: int) -> int:
    """Length of one stream's summary row."""
    return 1 + 3 * grid_w + histogram_width(bins)


@lru_cache(maxsize=None)
def reduce_rows_kernel(hist_width: int):
    """Pass 1 for histograms of up to ``hist_width`` bins.

    Launch with ``wp.launch_tiled(kernel, dim=(batch, grid_h), ...)``; the
    summary rows must be zero beforehand.
    """
    WIDTH = hist_width

    @wp.kernel(enable_backward=False, module="unique")
    def reduce_rows(
        maps: wp.array4d(dtype=wp.int32),
        summary: wp.array2d(dtype=wp.int32),
        grid_w: int,
        search_range: int,
        hist_offset: int,
    ):
        """maps : (batch, 4, grid_h, grid_w) int32, plane 0 read, plane 3 written; summary : (batch, L) int32."""
        b, gy, lane = wp.tid()
        hist = wp.tile_zeros(shape=(1, WIDTH), dtype=wp.int32, storage="shared")
        threads = wp.block_dim()
        steps = (grid_w + threads - 1) // threads
        # Every thread makes the same number of tile_scatter_add calls (it is cooperative).
        for step in range(steps):
            gx = step * threads + lane
            inside = gx < grid_w
            magnitude = int(0)
            if inside:
                magnitude = wp.abs(maps[b, 0, gy, gx])
                image = int(0)
                if search_range > 0:
                    image = magnitude * 255 // search_range
                maps[b, 3, gy, gx] = image
            wp.tile_scatter_add(hist, 0, magnitude, 1, inside)
        wp.tile_atomic_add(summary, hist, offset=(b, hist_offset))

    return reduce_rows


@lru_cache(maxsize=None)
def reduce_columns_kernel():
    """Pass 2. Launch with ``wp.launch_tiled(kernel, dim=(batch, grid_w), ...)``."""

    @wp.kernel(enable_backward=False, module="unique")
    def reduce_columns(
        maps: wp.array4d(dtype=wp.int32),
        summary: wp.array2d(dtype=wp.int32),
        grid_h: int,
        grid_w: int,
        bins: int,
        hist_offset: int,
    ):
        """maps : plane 0 read, plane 2 (mask, 0/1) written; summary : threshold and column results written."""
        b, gx, lane = wp.tid()
        # Threshold: the lowest bin of the peak (strictly greater replaces).
        # Every block computes it from the finished histogram; it is small.
        threshold = int(0)
        peak = summary[b, hist_offset]
        for i in range(1, bins):
            count = summary[b, hist_offset + i]
            if count > peak:
                peak = count
                threshold = i
        masked_rows = int(0)
        top = grid_h
        bottom = int(0)
        gy = lane
        while gy < grid_h:
            masked = wp.abs(maps[b, 0, gy, gx]) > threshold
            if masked:
                maps[b, 2, gy, gx] = 1
                masked_rows += 1
                top = wp.min(top, gy)
                bottom = wp.max(bottom, gy + 1)
            else:
                maps[b, 2, gy, gx] = 0
            gy += wp.block_dim()
        total = wp.tile_sum(wp.tile(masked_rows))
        lowest = wp.tile_min(wp.tile(top))
        highest = wp.tile_max(wp.tile(bottom))
        if lane == 0:
            summary[b, 1 + gx] = total[0]
            summary[b, 1 + grid_w + gx] = lowest[0]
            summary[b, 1 + 2 * grid_w + gx] = highest[0]
            if gx == 0:
                summary[b, 0] = threshold

    return reduce_columns
