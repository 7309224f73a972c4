"""submit/collect and pipelined(): the same results as process(), frame for frame, none dropped or repeated.

Every backend has the API: Warp CUDA and OpenCL streams queue a frame and
return (OpenCL's overlapped copies run here on PoCL), the others compute at
submit. Faults in flight rerun the frames in flight on the CPU, in order.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import bbme
from bbme.backends import get_backend
from bbme.backends.fallback import DeviceFaultError
from bbme.synthetic import SyntheticClip

from test_conformance import assert_same_result

PARAMS = dict(block_size=8, search_range=6, scale=1)


@pytest.fixture(scope="module")
def clip():
    return list(SyntheticClip(7, height=48, width=80, seed=9, pan=3))


def processed(backend, variant, frames, **params):
    detector = bbme.Detector(backend=backend, variant=variant, **dict(PARAMS, **params))
    return [detector.process(f) for f in frames]


def submitted(detector, frames, *, depth):
    """Submit ``frames`` keeping ``depth`` in flight; every result collected, in order."""
    out = []
    for frame in frames:
        detector.submit(frame)
        if detector.pending >= depth:
            out.append(detector.collect())
    while detector.pending:
        out.append(detector.collect())
    return out


def assert_same_sequence(expected, got, maps=True):
    assert len(got) == len(expected)
    assert expected[0] is None and got[0] is None
    for e, g in zip(expected[1:], got[1:]):
        assert_same_result(e, g, maps=maps)


@pytest.mark.parametrize("preset", ["paper", "default"])
@pytest.mark.parametrize("maps", [True, False])
def test_submit_collect_equals_process(engine, preset, maps, clip):
    backend, variant = engine
    expected = processed("numpy", None, clip, preset=preset, maps=maps)
    for depth in (1, 2):
        detector = bbme.Detector(backend=backend, variant=variant, preset=preset, maps=maps, **PARAMS)
        assert_same_sequence(expected, submitted(detector, clip, depth=depth), maps=maps)
        assert [r.frame_index for r in submitted(detector, clip[:3], depth=2)[1:]] == [8, 9]  # the stream goes on


def test_pipelined_generator(engine, clip):
    backend, variant = engine
    expected = processed("numpy", None, clip)
    detector = bbme.Detector(backend=backend, variant=variant, **PARAMS)
    assert_same_sequence(expected, list(detector.pipelined(iter(clip))))
    assert detector.pending == 0 and detector.frame_index == len(clip)
    # Back to process(): the stream continues from the last frame.
    assert detector.process(clip[0]).frame_index == len(clip)


def test_a_time_baseline_in_flight(engine, clip):
    # At 30 fps the default preset compares frames 0.1 s apart: three streams take the frames in turn.
    backend, variant = engine
    expected = processed("numpy", None, clip, fps=30.0)
    detector = bbme.Detector(backend=backend, variant=variant, fps=30.0, **PARAMS)
    assert detector.frame_gap == 3
    got = submitted(detector, clip, depth=2)
    assert_same_sequence(expected, got)
    assert [r.frame_gap for r in got[1:]] == [1, 2, 3, 3, 3, 3]


def test_mixed_with_process_and_reference(clip):
    expected = processed("numpy", None, clip)
    detector = bbme.Detector(backend="numpy", **PARAMS)
    got = [detector.process(clip[0]), detector.process(clip[1])]
    got += submitted(detector, clip[2:5], depth=2)
    got += [detector.process(f) for f in clip[5:]]
    assert_same_sequence(expected, got)


def test_batches(engine):
    backend, variant = engine
    clips = [SyntheticClip(5, height=48, width=80, seed=s, pan=p) for s, p in ((1, 2), (2, -3))]
    steps = np.stack([np.stack(list(c)) for c in clips], axis=1)
    reference = bbme.BatchDetector(streams=2, backend="numpy", **PARAMS)
    expected = [reference.process(s) for s in steps]
    detector = bbme.BatchDetector(streams=2, backend=backend, variant=variant, **PARAMS)
    got = submitted(detector, steps, depth=2)
    assert got[0] is None and len(got) == len(expected)
    for es, gs in zip(expected[1:], got[1:]):
        for e, g in zip(es, gs):
            assert_same_result(e, g)


def test_opencl_pinned_staging(clip, monkeypatch):
    # The mapped ALLOC_HOST_PTR buffers a GPU gets, forced on whatever OpenCL device is here.
    from bbme.backends.opencl.transfer import OverlappedCopies

    opencl = [n for n in bbme.backends() if n.startswith("opencl:")]
    if not opencl:
        pytest.skip("no OpenCL device here")
    monkeypatch.setattr(OverlappedCopies, "PINNED", True)
    expected = processed("numpy", None, clip)
    detector = bbme.Detector(backend=opencl[0], **PARAMS)
    assert_same_sequence(expected, submitted(detector, clip, depth=2))
    assert detector.memory()["host"] > 2 * clip[0].nbytes  # the two staging buffers at least
    detector.reset()  # closes the stream: unmaps and releases the pinned buffers


def test_frame_buffer(engine, clip):
    # Frames written into frame_buffer() (pinned staging on Warp CUDA, a host array elsewhere).
    backend, variant = engine
    expected = processed("numpy", None, clip)
    detector = bbme.Detector(backend=backend, variant=variant, **PARAMS)
    with pytest.raises(RuntimeError, match=r"frame_buffer\(\) needs the stream's frame shape"):
        detector.frame_buffer()
    got = [detector.process(clip[0])]
    for frame in clip[1:4]:
        buffer = detector.frame_buffer()
        assert buffer.shape == frame.shape and buffer.dtype == np.uint8
        buffer[...] = frame
        got.append(detector.process(buffer))
    for frame in clip[4:]:
        buffer = detector.frame_buffer()
        buffer[...] = frame
        detector.submit(buffer)
        got.append(detector.collect())
    assert_same_sequence(expected, got)
    batch = bbme.BatchDetector(streams=2, backend=backend, variant=variant, **PARAMS)
    batch.process(np.stack([clip[0], clip[1]]))
    assert batch.frame_buffer().shape == (2, *clip[0].shape)


def test_misuse_is_refused(clip):
    detector = bbme.Detector(backend="numpy", **PARAMS)
    with pytest.raises(RuntimeError, match="collect\\(\\) without a frame submitted"):
        detector.collect()
    detector.submit(clip[0])
    detector.submit(clip[1])
    with pytest.raises(RuntimeError, match=r"submit\(\) with 2 frames submitted and not yet collected \(at most 2\)"):
        detector.submit(clip[2])
    with pytest.raises(RuntimeError, match=r"process\(\) with 2 frame\(s\) submitted"):
        detector.process(clip[2])
    with pytest.raises(ValueError, match="frame must keep the stream's shape"):
        detector.submit(clip[2][:40])
    assert detector.pending == 2 and detector.collect() is None and detector.collect().frame_index == 1
    detector.submit(clip[2])
    detector.reset()  # discards what was in flight, with the stream
    assert detector.pending == 0 and detector.frame_index == 0
    assert detector.process(clip[0]) is None


@pytest.mark.parametrize("fault, at", [("upload", 0), ("upload", 3), ("launch", 1), ("launch", 4), ("download", 3)])
def test_faults_in_flight_fall_back_losing_nothing(engine, fault, at, clip, monkeypatch):
    from test_fallback import inject

    backend, variant = engine
    expected = processed("numpy", None, clip)
    record = inject(monkeypatch, backend, fault, frame=at)
    detector = bbme.Detector(backend=backend, variant=variant, fallback="cpu", **PARAMS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = submitted(detector, clip, depth=2)
    # Overlapping streams read results without download(); there the download fault cannot be injected.
    if record["raised"] == 0:
        assert fault == "download"
        assert_same_sequence(expected, got)
        return
    assert record["raised"] == 1
    assert_same_sequence(expected, got)
    assert [r.frame_index for r in got[1:]] == list(range(1, len(clip)))
    lines = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(lines) == 1 and "continuing on" in lines[0]
    assert get_backend(detector.backend).kind == "cpu"


def test_fault_in_flight_without_fallback(engine, clip, monkeypatch):
    from test_fallback import inject

    backend, variant = engine
    inject(monkeypatch, backend, "launch", frame=2)
    detector = bbme.Detector(backend=backend, variant=variant, **PARAMS)
    detector.submit(clip[0])
    detector.submit(clip[1])
    assert detector.collect() is None
    with pytest.raises(DeviceFaultError, match="failed on frame 2"):
        detector.submit(clip[2])
    # The stream stopped there: what was in flight is not collected from it, every call says why.
    assert detector.pending == 1
    for call in (detector.collect, lambda: detector.submit(clip[3])):
        with pytest.raises(DeviceFaultError, match="failed on frame 2: .*call reset"):
            call()
    detector.reset()
    assert detector.pending == 0 and detector.process(clip[0]) is None
