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

The search it captures is another variant's stream, named per kind of
device by :attr:`GraphStream.SEARCH`, which the graph stream holds
(:attr:`GraphStream.search`): that stream owns the buffers, uploads the
frames and downloads the results, and its
:meth:`~bbme.backends.warp.stream.WarpStream.capture_frame` gives the graphs;
the graph stream only decides, per step, whether to replay or to launch.
Everything else, device frames, the pinned staging buffer and the
overlapped ``submit``/``collect`` of CUDA included, is the search stream's.
On CUDA each graph ends with the copy of its frame's results into its
slot's pinned mirror, so that a frame from the host costs the host one
upload (a copy and two events), one replay and one wait.
"""

from __future__ import annotations

from ..base import Stream, load_object

__all__ = ["GraphStream"]


class GraphStream(Stream):
    """Another variant's per-frame launches, replayed from two captured graphs.

    ``preprocess`` of a frame that has a previous frame replays the whole
    frame's graph; ``match`` and ``reduce`` then find their work already
    queued. The first frame of a stream (nothing to match) only runs the
    preprocess kernels, directly. Every other step is the search stream's.
    """

    #: The variant whose launches are captured, per kind of device: the fastest
    #: search there. On a GPU the ``candidates`` search, which spreads a frame over
    #: enough threads to fill the device; on the CPU, which runs one lane per
    #: thread block, the ``tiled`` search. A variant named here must enqueue all
    #: its work from its ``_*_kernels`` methods on the calling thread.
    SEARCH = {"gpu": "candidates", "cpu": "tiled"}

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        from . import WarpBackend

        name = self.SEARCH[backend.kind]
        if name not in WarpBackend.VARIANTS or name == "graph":
            raise ValueError(f"the search a graph captures must be a Warp variant other than 'graph', got {name!r}")
        search = load_object(WarpBackend.VARIANTS[name])(backend, geometry, batch, confidence=confidence)
        search.variant = name
        super().__init__(backend, geometry, search.batch, confidence=confidence)
        #: The stream whose launches the graphs hold.
        self.search = search
        self._queued = False  # True while this frame's match and reduce are queued in its graph
        self._replayed = False  # True when this frame's graph, its results' copy included, is queued
        # WarpBackend.open_stream holds the device lock meanwhile: a CPU capture is process-wide in Warp.
        self._graphs = [search.capture_frame(slot) for slot in (0, 1)]

    # -- what the graph decides ------------------------------------------------------------------
    def preprocess(self) -> None:
        if self.primed:
            self.search.replay(self._graphs[self.search.current_slot])
            self._queued = self._replayed = True
        else:
            self.search.preprocess()
            self._queued = self._replayed = False

    def match(self) -> None:
        if not self._queued:
            self.search.match()

    def reduce(self) -> None:
        if self._queued:
            self._queued = False
        else:
            self.search.reduce()

    def advance(self) -> None:
        self.search.advance()
        self._queued = self._replayed = False

    # -- the search stream's ---------------------------------------------------------------------
    @property
    def device(self):
        return self.search.device

    @property
    def is_cuda(self) -> bool:
        return self.search.is_cuda

    @property
    def resident_preload(self) -> bool:
        return self.search.resident_preload

    def upload(self, frames) -> None:
        self.search.upload(frames)

    def upload_frames(self, frames) -> None:
        self.search.upload_frames(frames)  # CUDA frames are copied on the device, not through the host

    def input_buffer(self):
        return self.search.input_buffer()  # the pinned staging buffer on CUDA

    def submit(self, frames, *, maps: bool = True) -> None:
        """On CUDA, as the search stream's: the frame's upload overlaps the previous frame's replay."""
        if not self.search.is_cuda:
            super().submit(frames, maps=maps)
            return
        self.upload(frames)
        self.preprocess()
        self._queue_search(lambda: self.search.start_download(maps, copies_queued=self._replayed))

    def collect(self):
        if not self.search.is_cuda:
            return super().collect()
        ticket = super().collect()  # the oldest queued ticket, or Stream's error when none is
        return None if ticket is None else self.search.finish_download(ticket)

    def preload(self, frame_sets) -> None:
        self.search.preload(frame_sets)

    def use_preloaded(self, k: int) -> None:
        self.search.use_preloaded(k)

    def download(self, maps: bool):
        return self.search.download(maps, copies_queued=self._replayed)

    def synchronize(self) -> None:
        self.search.synchronize()

    def memory(self) -> dict[str, int]:
        return self.search.memory()

    def search_work(self) -> str:
        return self.search.search_work() + f" ({self.search.variant}, replayed from a graph)"

    def close(self) -> None:
        self.search.close()
        self._graphs = []
