"""The ``graph`` variant: each frame's launches replayed from a captured graph.

The launches of one frame (preprocess, block search, reduction) are captured
once, when the stream opens, and replayed with one ``wp.capture_launch`` per
frame: a CUDA graph on a GPU, Warp's recorded-operation replay on the CPU.
A graph holds fixed buffer addresses, while :meth:`advance` swaps the roles
of the two processed-frame buffers; rather than copying the current frame
into a fixed "previous" buffer every frame, two graphs are captured, one per
assignment of the buffers (which is current, which previous), and each frame
replays the one of its parity. That costs one more graph at open and no copy
per frame.
"""

from __future__ import annotations

from .tiled import TiledStream


class GraphStream(TiledStream):
    """:class:`TiledStream` whose per-frame launches replay from two captured graphs.

    ``preprocess`` of a frame that has a previous frame replays the whole
    frame's graph; ``match`` and ``reduce`` then find their work already
    queued. The first frame of a stream (nothing to match) only runs the
    preprocess kernels, directly.
    """

    def __init__(self, backend, geometry, batch=1):
        super().__init__(backend, geometry, batch)
        self._queued = False  # True while this frame's match and reduce are queued in its graph
        self._graphs = [self._capture(slot) for slot in (0, 1)]

    def _capture(self, slot: int):
        """Capture one frame's launches with processed-frame buffer ``slot`` as the current one."""
        wp = self._wp
        saved = self._cur
        self._cur = slot
        try:
            # Modules are loaded at open (see _load), so the capture loads none.
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                self._preprocess_kernels(slot)
                self._match_kernels()
                self._reduce_kernels()
        finally:
            self._cur = saved
        return capture.graph

    def preprocess(self) -> None:
        self._check_open()
        if self.primed:
            self._wp.capture_launch(self._graphs[self._cur])
            self._queued = True
        else:
            self._preprocess_kernels(self._cur)
            self._queued = False

    def match(self) -> None:
        self._check_open()
        if not self._queued:
            self._match_kernels()

    def reduce(self) -> None:
        self._check_open()
        if self._queued:
            self._queued = False
        else:
            self._reduce_kernels()

    def advance(self) -> None:
        super().advance()
        self._queued = False

    def _release(self) -> None:
        self._graphs = []
        super()._release()
