"""Frame interop (bbme.frames): every kind of array a detector takes, checked before any device work.

Host arrays that speak DLPack (NumPy's own ``__dlpack__``, Warp CPU arrays,
PyTorch CPU tensors) give exactly what the same values in NumPy give, on
every backend. CUDA arrays cannot be made here: their checks run on small
objects exposing the protocols (``__cuda_array_interface__``, DLPack on a
CUDA device); tests/test_gpu_frames.py runs real ones where a GPU is. The
pyopencl path is tested in tests/test_opencl_frames.py on PoCL.
"""

from __future__ import annotations

import numpy as np
import pytest

import bbme
from bbme.frames import Frames, as_frames, check_device_layout
from bbme.synthetic import SyntheticClip

from conftest import skip_unless_required
from test_conformance import assert_same_result

PARAMS = dict(block_size=8, search_range=6, scale=1)


class NumpyDLPack:
    """A host array that is no ndarray and speaks only DLPack (NumPy's own)."""

    def __init__(self, array):
        self._array = array

    def __dlpack__(self, stream=None, **kwargs):
        return self._array.__dlpack__(**kwargs)

    def __dlpack_device__(self):
        return self._array.__dlpack_device__()


class FakeCudaArray:
    """The shape of a CUDA array as ``__cuda_array_interface__`` (v3) describes it; no memory behind it."""

    def __init__(self, shape, *, typestr="|u1", strides=None, stream=None, device=None, pointer=0x7000_0000,
                 mask=None):
        self.__cuda_array_interface__ = {"shape": tuple(shape), "typestr": typestr, "data": (pointer, False),
                                         "strides": strides, "version": 3, "stream": stream, "mask": mask}
        if device is not None:
            self.__dlpack_device__ = lambda: (2, device)
            self.__dlpack__ = lambda stream=None: None


class FakeDLPack:
    """A DLPack tensor on some device, which nobody here can read."""

    def __init__(self, kind, ordinal=0):
        self._device = (kind, ordinal)

    def __dlpack__(self, stream=None):
        raise AssertionError("a refused tensor must not be read")

    def __dlpack_device__(self):
        return self._device


@pytest.fixture(scope="module")
def clip():
    return list(SyntheticClip(4, height=48, width=64, seed=4, pan=2))


def results(backend, variant, frames, **params):
    detector = bbme.Detector(backend=backend, variant=variant, **dict(PARAMS, **params))
    out = [detector.process(f) for f in frames]
    assert out[0] is None
    return out[1:]


def torch_or_skip():
    try:
        import torch
    except ImportError:
        skip_unless_required("torch", "PyTorch is not installed (pip install torch==2.13.0, the CPU build)")
    return torch


# -- host DLPack arrays: exactly as NumPy, on every backend ------------------------------------------

def host_kinds():
    return ["numpy-dlpack", "warp-cpu", "torch-cpu", "torch-strided"]


def as_kind(kind, frame):
    if kind == "numpy-dlpack":
        return NumpyDLPack(frame)
    if kind == "warp-cpu":
        import warp as wp

        return wp.array(frame, dtype=wp.uint8, device="cpu")
    torch = torch_or_skip()
    if kind == "torch-cpu":
        return torch.from_numpy(frame.copy())
    # A non-contiguous view: every other column of a frame twice as wide.
    wide = np.repeat(frame, 2, axis=1)
    return torch.from_numpy(wide)[:, ::2]


@pytest.mark.parametrize("kind", host_kinds())
@pytest.mark.parametrize("preset", ["paper", "default"])
def test_host_dlpack_equals_numpy(engine, kind, preset, clip):
    backend, variant = engine
    expected = results("numpy", None, clip, preset=preset)
    got = results(backend, variant, [as_kind(kind, f) for f in clip], preset=preset)
    for e, g in zip(expected, got):
        assert_same_result(e, g)


@pytest.mark.parametrize("kind", host_kinds())
def test_host_dlpack_on_the_reference_and_in_batches(kind, clip):
    grey = [np.ascontiguousarray(f[..., 1]) for f in clip]
    for frames in (clip, grey):
        for e, g in zip(results("numpy", None, frames), results("numpy", None, [as_kind(kind, f) for f in frames])):
            assert_same_result(e, g)
    batch = np.stack([np.stack(clip), np.stack(clip[::-1])], axis=1)  # (time, 2, H, W, 3)
    plain = bbme.BatchDetector(streams=2, backend="numpy", **PARAMS)
    wrapped = bbme.BatchDetector(streams=2, backend="numpy", **PARAMS)
    for step in batch:
        expected, got = plain.process(step), wrapped.process(as_kind(kind, step))
        for e, g in zip(expected or [], got or []):
            assert_same_result(e, g)


def test_host_dlpack_classification():
    frame = np.arange(48 * 64, dtype=np.uint8).reshape(48, 64)
    frames = as_frames(NumpyDLPack(frame))
    assert frames.location == "host" and frames.protocol == "dlpack"
    assert frames.host.flags.c_contiguous and np.array_equal(frames.host, frame)
    assert as_frames(frame).protocol == "numpy"


# -- the same errors as NumPy frames, for every kind ------------------------------------------------

@pytest.mark.parametrize("kind", host_kinds())
def test_host_dlpack_errors_match_numpy(kind):
    detector = bbme.Detector(backend="numpy", **PARAMS)
    for bad in (np.zeros((48, 64), np.int16), np.zeros((48, 64, 4), np.uint8), np.zeros((2, 48, 64, 3), np.uint8)):
        if kind.startswith("warp") and bad.dtype != np.uint8:
            continue  # a Warp array of int16 is another dtype by construction
        with pytest.raises((TypeError, ValueError)) as numpy_error:
            detector.process(bad)
        wrapped = NumpyDLPack(bad) if kind != "torch-strided" else as_kind("torch-cpu", bad)
        with pytest.raises(numpy_error.type) as kind_error:
            detector.process(wrapped)
        assert str(kind_error.value) == str(numpy_error.value)


def test_not_an_array():
    for value, what in (([[0] * 64] * 48, "list"), ("frame.png", "str"), (None, "NoneType")):
        with pytest.raises(TypeError, match=rf"frame must be a uint8 array: numpy.ndarray, .* got {what}"):
            bbme.Detector(backend="numpy").process(value)


def test_other_dlpack_devices_are_refused():
    with pytest.raises(TypeError, match=r"got a DLPack array on ROCm device 1 \(FakeDLPack\)"):
        as_frames(FakeDLPack(10, 1))


# -- CUDA arrays: refused where they cannot be read, checked where they can ----------------------

def test_cuda_array_classification():
    frames = as_frames(FakeCudaArray((48, 64, 3), stream=7, device=0))
    assert (frames.location, frames.protocol, frames.shape, frames.strides) == \
        ("cuda", "cuda_array_interface", (48, 64, 3), (192, 3, 1))
    assert frames.stream == 7 and frames.device == 0 and frames.pointer == 0x7000_0000
    assert frames.describe() == "a CUDA array on cuda:0 (test_frames.FakeCudaArray)"
    batched = frames.batched()
    assert batched.shape == (1, 48, 64, 3) and batched.strides == (48 * 192, 192, 3, 1) and batched.contiguous
    dl = as_frames(FakeDLPack(2, 1))
    assert dl.location == "cuda" and dl.protocol == "dlpack" and dl.device == 1 and not dl.resolved


@pytest.mark.parametrize("backend", ["numpy", "warp:cpu", "opencl", "opencv-stereobm"])
def test_cuda_arrays_refused_by_host_backends_before_any_work(backend, clip):
    if backend not in bbme.backends():
        pytest.skip(f"{backend} cannot run here")
    detector = bbme.Detector(backend=backend, **PARAMS)
    detector.process(clip[0])
    for fake in (FakeCudaArray((48, 64, 3), device=0), FakeDLPack(2, 0)):
        with pytest.raises(TypeError, match=rf"backend '{detector.backend}' .*frame is a CUDA array"):
            detector.process(fake)
    # Nothing happened to the stream: the next frame is compared with the first.
    assert_same_result(results(backend, None, clip[:2])[0], detector.process(clip[1]))


@pytest.mark.parametrize("fake, error, words", [
    (FakeCudaArray((48, 64, 3), typestr="<f4"), TypeError, "frame must have dtype uint8, got float32"),
    (FakeCudaArray((48, 64, 4)), ValueError, "must have 3 channels"),
    (FakeCudaArray((48,)), ValueError, "must be 2-dimensional"),
    (FakeCudaArray((48, 64, 3), strides=(192, 1, 64)), ValueError, "C-contiguous or pitched"),
    (FakeCudaArray((48, 64), strides=(-64, 1)), ValueError, r"got shape \(48, 64\) with strides \(-64, 1\)"),
    (FakeCudaArray((48, 64), mask=object()), TypeError, "masked"),
])
def test_cuda_array_errors(fake, error, words):
    with pytest.raises(error, match=words):
        as_frames(fake)


def test_cuda_array_batch_errors():
    with pytest.raises(ValueError, match=r"frames must have shape \(streams=2, H, W\)"):
        as_frames(FakeCudaArray((3, 48, 64)), name="frames", batch=2)
    with pytest.raises(TypeError, match=r"frames\[i\] must have dtype uint8"):
        as_frames(FakeCudaArray((2, 48, 64), typestr="<u2"), name="frames", batch=2)
    frames = as_frames(FakeCudaArray((2, 48, 64), strides=(48 * 80, 80, 1)), name="frames", batch=2)
    assert frames.shape == (2, 48, 64) and not frames.contiguous


@pytest.mark.parametrize("shape, strides, batch, ok", [
    ((48, 64), (64, 1), None, True),
    ((48, 64), (128, 1), None, True),          # pitched rows
    ((48, 64), (32, 1), None, False),          # rows overlap
    ((48, 64, 3), (256, 3, 1), None, True),    # pitched BGR
    ((48, 64, 3), (192, 1, 64), None, False),  # planar
    ((2, 48, 64), (48 * 64, 64, 1), 2, True),
    ((2, 48, 64), (64, 64, 1), 2, False),      # frames overlap
    ((1, 48, 64), (0, 64, 1), 1, True),        # one frame: its step does not matter
    ((2, 48, 64, 3), (48 * 256, 256, 3, 1), 2, True),
])
def test_device_layouts(shape, strides, batch, ok):
    frames = Frames(location="cuda", protocol="cuda_array_interface", shape=shape, strides=strides, source=None)
    if ok:
        check_device_layout(frames, "frame", batch=batch)
    else:
        with pytest.raises(ValueError, match="C-contiguous or pitched"):
            check_device_layout(frames, "frame", batch=batch)


def test_warp_view_of_pitched_device_frames_copies_exactly():
    # The view Warp CUDA streams copy from, built here over host memory on Warp's CPU device.
    import warp as wp

    from bbme.backends.warp.transfer import device_view

    rng = np.random.default_rng(3)
    wide = rng.integers(0, 256, (48, 80, 3), dtype=np.uint8)  # rows 240 bytes apart, 192 used
    frame = wide[:, 8:72]
    frames = Frames(location="cuda", protocol="cuda_array_interface", shape=frame.shape, strides=frame.strides,
                    source=wide, pointer=frame.ctypes.data).batched()
    destination = wp.zeros((1, 48, 64, 3), dtype=wp.uint8, device="cpu")
    wp.copy(destination, device_view(frames, "cpu"))
    assert np.array_equal(destination.numpy()[0], frame)
