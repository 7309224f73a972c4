"""The ``naive`` OpenCL variant: one work-item per block, straight from global memory."""

from __future__ import annotations

from .stream import OpenCLStream


class NaiveStream(OpenCLStream):
    """Every block searches all its candidates in tie-break order (``opencl_naive.cl``).

    The baseline the other variants are measured against; no local memory,
    no vectors, no pruning.
    """

    MATCH_SOURCE = "opencl_naive.cl"
    MATCH_KERNEL = "match_naive"
