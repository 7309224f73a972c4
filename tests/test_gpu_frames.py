"""CUDA arrays as frames on Warp CUDA backends: exactly the same results as the same frames from the host.

Runs where a Warp CUDA backend is usable and the producing library is
installed (CuPy, PyTorch with CUDA, Numba; Warp's own CUDA arrays always
there): each kind of array, contiguous and pitched, BGR and grey, one
stream and batches, produced on a stream of its own, through process() and
submit()/collect(). Elsewhere each test skips, saying what is missing
(bench/gpu_frames.sh runs these on a GPU machine).
"""

from __future__ import annotations

from contextlib import contextmanager, nullcontext

import numpy as np
import pytest

import bbme
from bbme.backends import get_backend
from bbme.synthetic import SyntheticClip

from conftest import kernel_engines
from test_conformance import assert_same_result

PARAMS = dict(block_size=8, search_range=8, scale=2)
CUDA = [e for e in kernel_engines() if e[0].startswith("warp:cuda")]
pytestmark = pytest.mark.skipif(not CUDA, reason="no Warp CUDA backend here (no NVIDIA GPU or driver)")
PRODUCERS = ["warp", "cupy", "torch", "numba"]


@pytest.fixture(params=CUDA, ids=[f"{b}/{v}" for b, v in CUDA])
def cuda_engine(request):
    return request.param


@pytest.fixture(scope="module")
def clip():
    return list(SyntheticClip(6, height=96, width=160, seed=12, pan=3))


class Producer:
    """Puts host frames on CUDA device ``ordinal`` with one library, on a (non-blocking) stream of its own.

    CuPy and PyTorch name their *current* stream in ``__cuda_array_interface__``,
    so frames are given to the detector inside :meth:`context`; Numba names
    the array's own stream; Warp arrays name none (they are made on Warp's
    current stream, the detector's).
    """

    def __init__(self, name: str, ordinal: int):
        self.name, self.ordinal = name, ordinal
        self.stream = None
        if name == "warp":
            import warp as wp

            self.lib = wp
        elif name == "cupy":
            self.lib = pytest.importorskip("cupy", reason="CuPy is not installed")
            with self.lib.cuda.Device(ordinal):
                self.stream = self.lib.cuda.Stream(non_blocking=True)
        elif name == "torch":
            torch = pytest.importorskip("torch", reason="PyTorch is not installed")
            if not torch.cuda.is_available():
                pytest.skip("this PyTorch build has no CUDA")
            self.lib = torch
            self.stream = torch.cuda.Stream(torch.device("cuda", ordinal))
        else:
            self.lib = pytest.importorskip("numba.cuda", reason="Numba is not installed")
            with self.lib.gpus[ordinal]:
                self.stream = self.lib.stream()

    @contextmanager
    def context(self):
        if self.name == "cupy":
            with self.lib.cuda.Device(self.ordinal), self.stream:
                yield
        elif self.name == "torch":
            with self.lib.cuda.stream(self.stream):
                yield
        else:
            yield

    def put(self, frame: np.ndarray, *, pitched: bool = False):
        """``frame`` on the device (inside :meth:`context`); pitched: a crop of a wider array."""
        data = frame
        if pitched:
            data = np.zeros((frame.shape[0], frame.shape[1] + 32, *frame.shape[2:]), np.uint8)
            data[:, 16:16 + frame.shape[1]] = frame
        if self.name == "warp":
            array = self.lib.array(data, dtype=self.lib.uint8, device=f"cuda:{self.ordinal}")
        elif self.name == "cupy":
            array = self.lib.asarray(data)
        elif self.name == "torch":
            array = self.lib.from_numpy(data).pin_memory().to(self.lib.device("cuda", self.ordinal),
                                                                non_blocking=True)
        else:
            array = self.lib.to_device(data, stream=self.stream)
        return array[:, 16:16 + frame.shape[1]] if pitched else array


def run(backend, variant, frames, *, submit=False, make=None, pitched=False, **params):
    """Results after the first frame; with ``make``, each frame put on the device as it is given."""
    detector = bbme.Detector(backend=backend, variant=variant, **dict(PARAMS, **params))
    with make.context() if make is not None else nullcontext():
        given = (make.put(f, pitched=pitched) for f in frames) if make is not None else iter(frames)
        if not submit:
            return [detector.process(f) for f in given][1:]
        return list(detector.pipelined(given))[1:]


@pytest.mark.parametrize("producer", PRODUCERS)
@pytest.mark.parametrize("pitched", [False, True], ids=["contiguous", "pitched"])
@pytest.mark.parametrize("preset", ["paper", "default"])
def test_cuda_frames_equal_host_frames(cuda_engine, producer, pitched, preset, clip):
    backend, variant = cuda_engine
    make = Producer(producer, get_backend(backend).device.ordinal)
    expected = run("numpy", None, clip, preset=preset)
    for submit in (False, True):
        got = run(backend, variant, clip, make=make, pitched=pitched, submit=submit, preset=preset)
        for e, g in zip(expected, got):
            assert_same_result(e, g)


@pytest.mark.parametrize("producer", PRODUCERS)
def test_cuda_grey_and_batches(cuda_engine, producer, clip):
    backend, variant = cuda_engine
    make = Producer(producer, get_backend(backend).device.ordinal)
    grey = [np.ascontiguousarray(f[..., 1]) for f in clip]
    for e, g in zip(run("numpy", None, grey), run(backend, variant, grey, make=make)):
        assert_same_result(e, g)
    steps = np.stack([np.stack(clip), np.stack(clip[::-1])], axis=1)
    plain = bbme.BatchDetector(streams=2, backend="numpy", **PARAMS)
    on_device = bbme.BatchDetector(streams=2, backend=backend, variant=variant, **PARAMS)
    with make.context():
        for step in steps:
            expected, got = plain.process(step), on_device.process(make.put(step))
            for e, g in zip(expected or [], got or []):
                assert_same_result(e, g)


def test_host_frames_pipelined_on_cuda(cuda_engine, clip):
    # Host frames through the pinned, double-buffered upload, one frame in flight.
    backend, variant = cuda_engine
    big = list(SyntheticClip(5, height=480, width=640, seed=2, pan=4))
    for frames in (clip, big):
        expected = run("numpy", None, frames)
        for e, g in zip(expected, run(backend, variant, frames, submit=True)):
            assert_same_result(e, g)


def test_producer_reuses_its_buffer(cuda_engine, clip):
    # One device buffer rewritten for every frame on the producer's stream: the copy is ordered between writes.
    torch = pytest.importorskip("torch", reason="PyTorch is not installed")
    if not torch.cuda.is_available():
        pytest.skip("this PyTorch build has no CUDA")
    backend, variant = cuda_engine
    device = torch.device("cuda", get_backend(backend).device.ordinal)
    stream = torch.cuda.Stream(device)
    buffer = torch.empty(clip[0].shape, dtype=torch.uint8, device=device)
    detector = bbme.Detector(backend=backend, variant=variant, **PARAMS)
    got = []
    with torch.cuda.stream(stream):
        hosts = [torch.from_numpy(f).pin_memory() for f in clip]
        for host in hosts:
            buffer.copy_(host, non_blocking=True)
            detector.submit(buffer)
            if detector.pending == detector.max_pending:
                got.append(detector.collect())
        while detector.pending:
            got.append(detector.collect())
    for e, g in zip(run("numpy", None, clip), got[1:]):
        assert_same_result(e, g)


def test_cuda_frames_on_another_device_are_refused(clip):
    import warp as wp

    if len(CUDA) == 0 or wp.get_cuda_device_count() < 2:
        pytest.skip("needs two CUDA devices")
    array = wp.array(clip[0], dtype=wp.uint8, device="cuda:1")
    with pytest.raises(ValueError, match=r"on cuda:1 .*runs on cuda:0"):
        bbme.Detector(backend="warp:cuda:0").process(array)


def test_cuda_frames_refused_by_opencl_and_cpu(clip):
    import warp as wp

    array = wp.array(clip[0], dtype=wp.uint8, device=CUDA[0][0].split(":", 1)[1])
    for backend in [n for n in bbme.backends() if n.startswith("opencl:") or n in ("numpy", "warp:cpu")]:
        with pytest.raises(TypeError, match="frame is a CUDA array"):
            bbme.Detector(backend=backend).process(array)


@pytest.mark.parametrize("dtype", ["float32", "vec3"])
def test_warp_cuda_arrays_of_another_dtype_are_refused(dtype, clip):
    # Warp's own CUDA arrays are read as they are (no DLPack view): their dtype is checked the same.
    import warp as wp

    device = CUDA[0][0].split(":", 1)[1]
    if dtype == "vec3":
        array = wp.zeros(clip[0].shape[:2], dtype=wp.vec3, device=device)
    else:
        array = wp.array(clip[0].astype(np.float32), dtype=wp.float32, device=device)
    with pytest.raises(TypeError, match="frame must have dtype uint8, got"):
        bbme.Detector(backend=CUDA[0][0]).process(array)


def test_following_warps_current_stream(cuda_engine, clip):
    # The caller switches Warp's current stream between frames: the detector follows it, in order.
    import warp as wp

    backend, variant = cuda_engine
    device = get_backend(backend).device
    detector = bbme.Detector(backend=backend, variant=variant, **PARAMS)
    streams = [wp.Stream(device), wp.Stream(device)]
    got = []
    for index, frame in enumerate(clip):
        with wp.ScopedStream(streams[index % 2]):
            got.append(detector.process(wp.array(frame, dtype=wp.uint8, device=device)))
    for e, g in zip(run("numpy", None, clip), got[1:]):
        assert_same_result(e, g)
