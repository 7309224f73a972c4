"""pyopencl arrays as frames: OpenCL backends read them on the device, exactly as the same frames from the host.

These run on every OpenCL device here (PoCL's CPU device in CI: a real
OpenCL device array, copied on the device, in the producer queue's order).
"""

from __future__ import annotations

import numpy as np
import pytest

import bbme
from bbme.backends import get_backend
from bbme.frames import as_frames, frames_to_host
from bbme.synthetic import SyntheticClip

from conftest import kernel_engines
from test_conformance import assert_same_result

PARAMS = dict(block_size=8, search_range=6, scale=1)
OPENCL = [e for e in kernel_engines() if e[0].startswith("opencl")]
pytestmark = pytest.mark.skipif(not OPENCL, reason="no OpenCL device here (pip install pocl-binary-distribution)")


@pytest.fixture(params=OPENCL, ids=[f"{b}/{v}" for b, v in OPENCL])
def opencl_engine(request):
    return request.param


@pytest.fixture(scope="module")
def clip():
    return list(SyntheticClip(5, height=48, width=64, seed=6, pan=3))


def queue_of(backend: str):
    """A queue of the backend's context other than its streams' own: the producer's."""
    import pyopencl as cl

    return cl.CommandQueue(get_backend(backend).context)


def to_device(queue, frame, *, pitched=False):
    """A pyopencl array of ``frame``: contiguous, or a crop of a wider array (pitched rows, an offset)."""
    import pyopencl.array as cla

    if not pitched:
        return cla.to_device(queue, np.ascontiguousarray(frame))
    wide = np.zeros((frame.shape[0] + 2, frame.shape[1] + 24, *frame.shape[2:]), np.uint8)
    wide[1:-1, 8:8 + frame.shape[1]] = frame
    return cla.to_device(queue, wide)[1:-1, 8:8 + frame.shape[1]]


def run(backend, variant, frames, **params):
    detector = bbme.Detector(backend=backend, variant=variant, **dict(PARAMS, **params))
    return [detector.process(f) for f in frames][1:]


@pytest.mark.parametrize("pitched", [False, True], ids=["contiguous", "pitched"])
@pytest.mark.parametrize("preset", ["paper", "default"])
def test_pyopencl_frames_equal_host_frames(opencl_engine, pitched, preset, clip):
    backend, variant = opencl_engine
    queue = queue_of(backend)
    device_frames = [to_device(queue, f, pitched=pitched) for f in clip]
    if pitched:
        assert not device_frames[0].flags.c_contiguous and device_frames[0].offset > 0
    for expected, got in zip(run("numpy", None, clip, preset=preset),
                             run(backend, variant, device_frames, preset=preset)):
        assert_same_result(expected, got)


def test_pyopencl_grey_and_batches(opencl_engine, clip):
    backend, variant = opencl_engine
    queue = queue_of(backend)
    grey = [np.ascontiguousarray(f[..., 2]) for f in clip]
    for expected, got in zip(run("numpy", None, grey), run(backend, variant, [to_device(queue, f) for f in grey])):
        assert_same_result(expected, got)
    steps = np.stack([np.stack(clip), np.stack(clip[::-1])], axis=1)  # (time, 2, H, W, 3)
    plain = bbme.BatchDetector(streams=2, backend="numpy", **PARAMS)
    on_device = bbme.BatchDetector(streams=2, backend=backend, variant=variant, **PARAMS)
    for step in steps:
        expected, got = plain.process(step), on_device.process(to_device(queue, step, pitched=True))
        for e, g in zip(expected or [], got or []):
            assert_same_result(e, g)


def test_producer_queue_order(opencl_engine, clip):
    # Frames written by kernels still queued on the producer's own queue: the copy waits for them.
    import pyopencl.array as cla

    backend, variant = opencl_engine
    queue = queue_of(backend)
    detector = bbme.Detector(backend=backend, variant=variant, **PARAMS)
    expected = run("numpy", None, clip)
    got = []
    buffer = cla.empty(queue, clip[0].shape, np.uint8)
    for frame in clip:
        source = cla.to_device(queue, frame)
        buffer[...] = source  # a copy queued on the producer's queue, not waited for here
        got.append(detector.process(buffer))
    for e, g in zip(expected, got[1:]):
        assert_same_result(e, g)


def test_pyopencl_refused_elsewhere(clip):
    opencl = OPENCL[0][0]
    frames = to_device(queue_of(opencl), clip[0])
    for backend in ("numpy", "warp:cpu"):
        if backend in bbme.backends():
            with pytest.raises(TypeError, match=rf"backend '{backend}' .* frame is a pyopencl array"):
                bbme.Detector(backend=backend).process(frames)
    # Another context of the same device: its buffers are not this backend's.
    import pyopencl as cl
    import pyopencl.array as cla

    other = cla.to_device(cl.CommandQueue(cl.Context([get_backend(opencl).device])), clip[0])
    with pytest.raises(ValueError, match=r"of another OpenCL context; .*get_backend\('opencl:\d+:\d+'\)\.context"):
        bbme.Detector(backend=opencl).process(other)
    with pytest.raises(TypeError, match="frame must have dtype uint8, got float32"):
        bbme.Detector(backend=opencl).process(cla.to_device(queue_of(opencl), clip[0].astype(np.float32)))
    strided = cla.to_device(queue_of(opencl), np.zeros((48, 128, 3), np.uint8))[:, ::2]
    with pytest.raises(ValueError, match="C-contiguous or pitched"):
        bbme.Detector(backend=opencl).process(strided)


def test_host_copy_of_pyopencl_frames(clip):
    frames = as_frames(to_device(queue_of(OPENCL[0][0]), clip[1], pitched=True))
    assert np.array_equal(frames_to_host(frames), clip[1])
    assert np.array_equal(frames_to_host(frames.batched()), clip[1][None])


def test_stream_reads_an_array_of_another_context_through_the_host(opencl_engine, clip):
    # What the CPU stream of a fallback from an OpenCL GPU meets: frames of the failed device's context.
    import pyopencl as cl

    from bbme.params import Params

    backend, variant = opencl_engine
    other = cl.CommandQueue(cl.Context([get_backend(backend).device]))
    geometry = Params(**PARAMS).geometry(clip[0].shape)
    outputs = {}
    for given in ("host", "other context"):
        stream = get_backend(backend).open_stream(geometry, variant=variant, batch=1)
        try:
            frames = [f[None] if given == "host" else as_frames(to_device(other, f)).batched() for f in clip[:2]]
            assert stream.run(frames[0]) is None
            outputs[given] = stream.run(frames[1])[0]
        finally:
            stream.close()
    assert np.array_equal(outputs["host"].motion, outputs["other context"].motion)
    assert np.array_equal(outputs["host"].cost, outputs["other context"].cost)


def test_pyopencl_frames_fall_back_to_the_cpu(opencl_engine, clip, monkeypatch):
    from test_fallback import inject

    backend, variant = opencl_engine
    queue = queue_of(backend)
    expected = run("numpy", None, clip)
    inject(monkeypatch, backend, "launch", frame=2)
    detector = bbme.Detector(backend=backend, variant=variant, fallback="cpu", **PARAMS)
    with pytest.warns(RuntimeWarning, match="failed on frame 2: .*continuing on"):
        got = [detector.process(to_device(queue, f)) for f in clip][1:]
    assert get_backend(detector.backend).kind == "cpu"
    for e, g in zip(expected, got):
        assert e.frame_index == g.frame_index and e.obstacles == g.obstacles
        assert np.array_equal(e.motion, g.motion) and np.array_equal(e.cost, g.cost)
