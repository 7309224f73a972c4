"""Per-band copies of the kernels the ``split`` variant runs from several host threads at once.

Warp 1.19 gives every CPU kernel module one static tile-storage pointer that
each of its kernels writes when it starts (``warp/native/tile.h``), so two
threads must never run kernels of one module at the same time. The copies of
band ``i`` (preprocessing, block sums, texture, the pruned searches with and
without the runner-up) form a Warp module of their own,
``bbme_split_band_<i>``: each band's thread runs only its own module, and the
bands share nothing. The copies are the kernels of
:mod:`bbme.kernels.warp_common` and :mod:`bbme.kernels.warp_pruned`,
compiled again under another name; their results are the same bit for bit.
"""

from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import warp as wp

from . import warp_common, warp_pruned


class BandKernels(NamedTuple):
    """The kernels of one band, all in ``module``."""

    module: object
    preprocess: object
    column_sums: object
    window_sums: object
    #: The block search: the pruned one, or for a confidence stream the one keeping the runner-up.
    match_pruned: object
    #: Step 4c (confidence streams only, else None).
    texture: object | None


@lru_cache(maxsize=None)
def band_kernels(band: int, confidence: bool = False) -> BandKernels:
    """The kernel copies of band ``band`` (>= 0), made once per process.

    A confidence stream's copies (``confidence``) are a module of their own,
    so that paper streams compile none of the confidence code.
    """
    if isinstance(band, bool) or not isinstance(band, int) or band < 0:
        raise ValueError(f"band must be an int >= 0, got {band!r}")
    module = f"bbme_split_band_{band}" + ("_confidence" if confidence else "")

    def copy(kernel):
        return wp.kernel(kernel.func, name=f"{kernel.key}_band{band}", module=module, enable_backward=False)

    return BandKernels(
        module=wp.get_module(module),
        preprocess=copy(warp_common.preprocess),
        column_sums=copy(warp_common.column_sums),
        window_sums=copy(warp_common.window_sums),
        match_pruned=copy(warp_pruned.match_pruned_confidence if confidence else warp_pruned.match_pruned),
        texture=copy(warp_common.texture) if confidence else None,
    )
