"""Device faults: injected into real streams, they raise a clear error, or the CPU takes over losing nothing.

Faults are injected into the stream a backend opens: a kernel launch that
raises (``reduce``), a copy that raises (``upload`` to the device, ``download``
from it), a driver error of the backend's own type, and a lost context (the
stream's device state released underneath it, so its next step fails).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import bbme
from bbme.backends import get_backend
from bbme.backends.fallback import DeviceFaultError, check_fallback, cpu_backend_for
from bbme.synthetic import SyntheticClip

FRAMES = 7
PARAMS = dict(block_size=8, search_range=6, scale=1)
FAULTS = ["launch", "upload", "download", "driver", "lost-context"]


def driver_error(backend: str) -> Exception:
    """An error of the type the backend's driver raises."""
    if backend.startswith("opencl"):
        import pyopencl as cl

        record = cl._cl._ErrorRecord(msg="clEnqueueNDRangeKernel failed: OUT_OF_RESOURCES", code=-5,
                                     routine="clEnqueueNDRangeKernel")
        return cl.RuntimeError(record)
    return RuntimeError("Warp CUDA error 700: an illegal memory access was encountered")


def inject(monkeypatch, backend: str, fault: str, frame: int, stream: int = 1) -> dict:
    """Make the ``stream``-th stream ``backend`` opens from now fail with ``fault`` on frame ``frame``.

    Only that stream fails; the others (after ``reset()``) are sound.
    Returns a record of what was injected.
    """
    target = get_backend(backend)
    opened = target.open_stream
    which = stream
    record = {"streams": 0, "raised": 0}

    def open_stream(geometry, *, variant=None, batch=1, **options):
        stream = opened(geometry, variant=variant, batch=batch, **options)
        record["streams"] += 1
        if record["streams"] != which:
            return stream
        step = {"launch": "reduce", "upload": "upload", "download": "download", "driver": "reduce",
                "lost-context": "upload"}[fault]
        real = getattr(stream, step)
        seen = {"calls": 0}

        def failing(*args, **kwargs):
            seen["calls"] += 1
            # upload runs for every frame; reduce and download from the second frame on.
            index = seen["calls"] - 1 if step == "upload" else seen["calls"]
            if index == frame:
                record["raised"] += 1
                if fault == "lost-context":
                    stream.close()  # the device state is gone: the real step below fails
                elif fault == "driver":
                    raise driver_error(backend)
                else:
                    raise RuntimeError(f"injected {fault} failure")
            return real(*args, **kwargs)

        setattr(stream, step, failing)
        return stream

    monkeypatch.setattr(target, "open_stream", open_stream)
    return record


def results_of(detector, frames) -> list[bbme.Result]:
    return [r for r in map(detector.process, frames) if r is not None]


def same(a: bbme.Result, b: bbme.Result) -> bool:
    return (a.frame_index == b.frame_index and a.threshold == b.threshold and a.obstacles == b.obstacles
            and all(np.array_equal(getattr(a, f), getattr(b, f))
                    for f in ("motion", "cost", "mask", "histogram", "projection", "column_top", "column_bottom")))


#: The cases below name Warp's CPU backend (a GPU machine's Warp may lack its CPU compiler).
needs_warp_cpu = pytest.mark.skipif("warp:cpu" not in bbme.backends(), reason="needs the warp:cpu backend: "
                                    f"{bbme.unavailable().get('warp:cpu', 'not listed')}")


@pytest.fixture(scope="module")
def clip():
    return list(SyntheticClip(FRAMES, height=72, width=96, seed=2, pan=3))


@pytest.mark.parametrize("fault", FAULTS)
def test_fallback_loses_no_frame(engine, fault, clip, monkeypatch):
    backend, variant = engine
    undisturbed = results_of(bbme.Detector(backend=backend, variant=variant, **PARAMS), clip)
    record = inject(monkeypatch, backend, fault, frame=3)
    detector = bbme.Detector(backend=backend, variant=variant, fallback="cpu", **PARAMS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        got = results_of(detector, clip)
    assert record["raised"] == 1
    assert [r.frame_index for r in got] == list(range(1, FRAMES))
    assert all(same(u, g) for u, g in zip(undisturbed, got))
    assert [r.backend for r in got[:2]] == [get_backend(backend).name] * 2
    assert get_backend(detector.backend).kind == "cpu" and detector.backend != get_backend(backend).name
    assert {r.backend for r in got[2:]} == {detector.backend}
    lines = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(lines) == 1 and "\n" not in lines[0]
    assert f"{backend!r}" in lines[0] or f"{get_backend(backend).name!r}" in lines[0]
    assert "failed on frame 3" in lines[0] and "from frame 2" in lines[0]


@pytest.mark.parametrize("fault", ["launch", "driver", "lost-context"])
def test_without_fallback_a_clear_error_then_reset(engine, fault, clip, monkeypatch):
    backend, variant = engine
    inject(monkeypatch, backend, fault, frame=2)
    detector = bbme.Detector(backend=backend, variant=variant, **PARAMS)
    detector.process(clip[0])
    detector.process(clip[1])
    name = get_backend(backend).name
    with pytest.raises(DeviceFaultError, match=rf"backend '{name}' \(variant '{variant}'\) failed on frame 2: ") as error:
        detector.process(clip[2])
    assert error.value.frame == 2 and error.value.backend == name
    with pytest.raises(DeviceFaultError, match="failed on frame 2: .*call reset"):
        detector.process(clip[3])
    assert detector.frame_index == 2
    detector.reset()  # a fresh stream on the same backend
    assert detector.process(clip[0]) is None
    assert detector.process(clip[1]).backend == name


@needs_warp_cpu
def test_fault_on_the_first_frame_and_at_open(clip, monkeypatch):
    reference = results_of(bbme.Detector(backend="numpy", **PARAMS), clip)
    inject(monkeypatch, "warp:cpu", "upload", frame=0)
    with pytest.warns(RuntimeWarning, match="failed on frame 0: .* from frame 0"):
        got = results_of(bbme.Detector(backend="warp:cpu", fallback="cpu", **PARAMS), clip)
    assert all(same(r, g) for r, g in zip(reference, got)) and len(got) == FRAMES - 1

    def broken(geometry, *, variant=None, batch=1, **options):
        raise RuntimeError("injected: no context")

    monkeypatch.setattr(get_backend("warp:cpu"), "open_stream", broken)
    with pytest.warns(RuntimeWarning, match="failed opening a stream for frame 0: .*continuing on"):
        got = results_of(bbme.Detector(backend="warp:cpu", fallback="cpu", **PARAMS), clip)
    assert all(same(r, g) for r, g in zip(reference, got)) and len(got) == FRAMES - 1
    with pytest.raises(DeviceFaultError, match="failed opening a stream for frame 0: RuntimeError: injected"):
        bbme.Detector(backend="warp:cpu", **PARAMS).process(clip[0])


@needs_warp_cpu
def test_batch_detector_falls_back_too(monkeypatch):
    clips = [SyntheticClip(5, height=72, width=96, seed=s) for s in (1, 2)]
    frames = np.stack([np.stack(list(c)) for c in clips], axis=1)
    undisturbed = bbme.BatchDetector(streams=2, backend="warp:cpu", **PARAMS)
    expected = [undisturbed.process(f) for f in frames][1:]
    inject(monkeypatch, "warp:cpu", "download", frame=2)
    detector = bbme.BatchDetector(streams=2, backend="warp:cpu", fallback="cpu", **PARAMS)
    with pytest.warns(RuntimeWarning, match="failed on frame 2"):
        got = [detector.process(f) for f in frames][1:]
    assert all(same(e, g) for es, gs in zip(expected, got) for e, g in zip(es, gs))


@needs_warp_cpu
def test_bad_input_is_not_a_device_fault(clip):
    detector = bbme.Detector(backend="warp:cpu", fallback="cpu", **PARAMS)
    detector.process(clip[0])
    with pytest.raises(ValueError, match="frame must keep the stream's shape"):
        detector.process(clip[0][:40])
    assert detector.backend == "warp:cpu" and detector.process(clip[1]).frame_index == 1


def test_fallback_choice_and_validation():
    for name in bbme.backends():
        backend = get_backend(name)
        if not backend.exact:
            continue
        chosen = cpu_backend_for(backend)
        assert chosen[-1].name == "numpy" and all(b.kind == "cpu" and b.exact for b in chosen)
        if backend.kind == "cpu" and backend.family != "numpy":
            assert backend.family not in {b.family for b in chosen}
        assert len({b.name for b in chosen}) == len(chosen)
    assert check_fallback(None) is None and check_fallback("cpu") == "cpu"
    with pytest.raises(ValueError, match="fallback must be None or 'cpu', got 'gpu'"):
        bbme.Detector(backend="numpy", fallback="gpu")
    with pytest.raises(TypeError, match="fallback must be None or 'cpu', got bool True"):
        bbme.Detector(backend="numpy", fallback=True)


@needs_warp_cpu
def test_command_line_fallback(tmp_path, monkeypatch, capsys):
    from bbme.cli import main
    from bbme.video import VideoFileWriter

    source = tmp_path / "clip.avi"
    with VideoFileWriter(source, 10) as writer:
        for frame in SyntheticClip(8, height=72, width=96, seed=6):
            writer.write(frame)
    options = ["--backend", "warp:cpu", "--block-size", "8", "--search-range", "6", "--scale", "1", "--no-progress"]
    assert main(["detect", str(source), "--json", str(tmp_path / "calm.jsonl"), *options]) == 0
    capsys.readouterr()

    def records(name):
        lines = (tmp_path / name).read_text().splitlines()
        return [{k: v for k, v in json.loads(line).items() if k not in ("time_s", "latency_s")} for line in lines]

    # The command warms the detector up on a stream of its own first: the run's stream is the second.
    inject(monkeypatch, "warp:cpu", "launch", frame=4, stream=2)
    assert main(["detect", str(source), "--json", str(tmp_path / "fell.jsonl"), "--fallback", "cpu", *options]) == 0
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("bbme: warning: backend 'warp:cpu' (variant 'split') failed on frame 4")
    assert "from frame 3" in err[0]
    assert records("fell.jsonl") == records("calm.jsonl")

    inject(monkeypatch, "warp:cpu", "driver", frame=4, stream=2)
    assert main(["detect", str(source), "--json", str(tmp_path / "stopped.jsonl"), *options]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "backend 'warp:cpu' (variant 'split') failed on frame 4: RuntimeError" in err[0]
    assert err[0].endswith("what was processed is written")
    assert records("stopped.jsonl") == records("calm.jsonl")[:3]


def test_when_no_cpu_backend_can_take_over(clip, monkeypatch):
    from bbme.backends import fallback

    inject(monkeypatch, "numpy", "launch", frame=2)
    monkeypatch.setattr(fallback, "cpu_backend_for", lambda failed: [get_backend("numpy")])
    numpy_open = get_backend("numpy").open_stream
    calls = {"n": 0}

    def second_open_fails(geometry, **kwargs):
        calls["n"] += 1
        if calls["n"] > 1:
            raise RuntimeError("injected: no memory")
        return numpy_open(geometry, **kwargs)

    monkeypatch.setattr(get_backend("numpy"), "open_stream", second_open_fails)
    detector = bbme.Detector(backend="numpy", fallback="cpu", **PARAMS)
    detector.process(clip[0])
    detector.process(clip[1])
    with pytest.raises(DeviceFaultError, match="failed on frame 2: .*no CPU backend could take over: numpy: "
                                               "RuntimeError: injected: no memory"):
        detector.process(clip[2])
    with pytest.raises(DeviceFaultError, match="failed on frame 2"):
        detector.process(clip[3])
