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

The search it captures is another variant's, named per kind of device by
:attr:`GraphStream.SEARCH`: opening a ``GraphStream`` gives an instance of
``GraphStream[<variant>]``, a class deriving from both ``GraphStream`` and that
variant's stream class, so the graph holds exactly that variant's launches.
"""

from __future__ import annotations

from functools import lru_cache

from ..base import load_object
from .stream import WarpStream


class GraphStream(WarpStream):
    """Another variant's per-frame launches, replayed from two captured graphs.

    ``preprocess`` of a frame that has a previous frame replays the whole
    frame's graph; ``match`` and ``reduce`` then find their work already
    queued. The first frame of a stream (nothing to match) only runs the
    preprocess kernels, directly.
    """

    #: The variant whose launches are captured, per kind of device: the fastest
    #: search there. On a GPU the ``candidates`` search, which spreads a frame over
    #: enough threads to fill the device; on the CPU, which runs one lane per
    #: thread block, the ``tiled`` search. A variant named here must enqueue all
    #: its work from its ``_*_kernels`` methods on the calling thread.
    SEARCH = {"gpu": "candidates", "cpu": "tiled"}

    def __new__(cls, backend, geometry, batch=1, *, confidence=False):
        if cls is GraphStream:
            cls = graph_over(cls.SEARCH[backend.kind])
        return super().__new__(cls)

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        super().__init__(backend, geometry, batch, confidence=confidence)
        self._queued = False  # True while this frame's match and reduce are queued in its graph
        self._graphs = [self._capture(slot) for slot in (0, 1)]

    def _capture(self, slot: int):
        """Capture one frame's launches with processed-frame buffer ``slot`` as the current one."""
        wp = self._wp
        saved = self._cur
        self._cur = slot
        # A CPU capture is process-wide in Warp: WarpBackend.open_stream holds the device lock meanwhile.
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
        with self._lock:
            if self.primed:
                self._wp.capture_launch(self._graphs[self._cur])
                self._queued = True
            else:
                self._preprocess_kernels(self._cur)
                self._queued = False

    def match(self) -> None:
        self._check_open()
        if not self._queued:
            with self._lock:
                self._match_kernels()

    def reduce(self) -> None:
        self._check_open()
        if self._queued:
            self._queued = False
        else:
            with self._lock:
                self._reduce_kernels()

    def advance(self) -> None:
        super().advance()
        self._queued = False

    def _release(self) -> None:
        self._graphs = []
        super()._release()


@lru_cache(maxsize=None)
def graph_over(variant: str) -> type:
    """The class ``GraphStream[variant]``: :class:`GraphStream` capturing the launches of ``variant``."""
    from . import WarpBackend

    if variant not in WarpBackend.VARIANTS or variant == "graph":
        raise ValueError(f"the search a graph captures must be a Warp variant other than 'graph', got {variant!r}")
    search = load_object(WarpBackend.VARIANTS[variant])
    return type(f"GraphStream[{variant}]", (GraphStream, search), {
        "__module__": __name__,
        "__doc__": f"{GraphStream.__doc__.splitlines()[0]} The launches are those of {search.__name__}.",
    })
