"""Conformance of step 3b, the vertical registration: every kernel backend and variant equals the reference.

Streams whose geometry has a ``vertical_range`` search a registered copy of
the previous frame (docs/ALGORITHM.md step 3b). Each test body runs once on
the reference stream and once on the device stream and compares every output
exactly; the frames are made so that the reference's shift is not always 0
(checked), so a device that skipped or mis-chose the shift would differ.
"""

from __future__ import annotations

import numpy as np
import pytest

from bbme import reference
from bbme.backends import get_backend
from bbme.params import Params
from bbme.synthetic import textured_image

from test_conformance import SMALL_FIELDS, assert_same_array

FIELDS = SMALL_FIELDS + ("motion", "cost", "mask", "motion_image")
CONFIDENCE_FIELDS = ("second", "texture", "vertical_texture")

#: shape, block size, search range, scale, vertical range.
CASES = {
    "paper-640x480": ((480, 640, 3), 8, 16, 2, 3),
    "grey-not-multiple": ((61, 83), 8, 5, 1, 2),
    "scale3-bgr": ((75, 100, 3), 4, 6, 3, 3),
    "range-1": ((40, 64), 4, 9, 1, 1),
    "wide-range": ((48, 90), 6, 4, 1, 7),
    "halves-without-rows": ((16, 40), 8, 3, 1, 8),
}


def nodding_frames(shape, steps, seed):
    """Frames of one texture, the window moved by the (dy, dx) of each step, with one frame of noise."""
    rng = np.random.default_rng(seed)
    height, width = shape[:2]
    margin = 12
    canvas = textured_image(height + 2 * margin, width + 2 * margin, rng)
    if len(shape) == 2:
        canvas = canvas[..., 1]
    frames, y, x = [], margin, margin
    for dy, dx in [(0, 0)] + list(steps):
        y, x = y + dy, x + dx
        frames.append(np.ascontiguousarray(canvas[y:y + height, x:x + width]))
    frames.insert(3, rng.integers(0, 256, frames[0].shape, dtype=np.uint8))
    return frames


STEPS = [(2, -3), (-3, 1), (0, 2), (1, 0), (-1, -2), (3, 4)]


def run_outputs(backend, variant, frames, geometry, *, confidence, maps=True):
    stream = get_backend(backend).open_stream(geometry, variant=variant, confidence=confidence)
    try:
        outputs = [stream.run(f[None], maps=maps) for f in frames]
    finally:
        stream.close()
    return [o[0] for o in outputs[1:]]


def reference_shifts(frames, geometry):
    g = geometry
    processed = [reference.preprocess(f, g.scale) for f in frames]
    rows = g.searched_rows
    return [reference.vertical_shift(reference.shift_costs(reference.row_sums(p, rows), reference.row_sums(c, rows),
                                                           g.vertical_range))
            for p, c in zip(processed, processed[1:])]


def check(engine, case, *, confidence, maps=True):
    shape, block_size, search_range, scale, vertical_range = CASES[case]
    geometry = Params(block_size=block_size, search_range=search_range, scale=scale).geometry(
        shape, vertical_range=vertical_range)
    frames = nodding_frames(shape, STEPS, seed=len(case))
    shifts = reference_shifts(frames, geometry)
    if case != "halves-without-rows":
        assert any(shifts), f"the frames of {case} never make the reference shift: {shifts}"
    else:
        assert not any(shifts)  # no rows in either half: every shift costs 0, and 0 wins
    ref = run_outputs("numpy", None, frames, geometry, confidence=confidence, maps=maps)
    dev = run_outputs(*engine, frames, geometry, confidence=confidence, maps=maps)
    for r, d in zip(ref, dev):
        for name in SMALL_FIELDS + (FIELDS if maps else ()) + (CONFIDENCE_FIELDS if confidence else ()):
            assert_same_array(name, getattr(r, name), getattr(d, name))


@pytest.mark.parametrize("confidence", [False, True], ids=["paper-stream", "confidence-stream"])
@pytest.mark.parametrize("case", list(CASES))
def test_registered_search(engine, case, confidence):
    check(engine, case, confidence=confidence)


def test_registered_search_without_maps(engine):
    check(engine, "range-1", confidence=True, maps=False)


def test_registration_changes_the_search():
    # The tests above can fail: a nodding camera's search differs with and without step 3b.
    shape, block_size, search_range, scale, vertical_range = CASES["grey-not-multiple"]
    params = Params(block_size=block_size, search_range=search_range, scale=scale)
    frames = nodding_frames(shape, STEPS, seed=3)
    with_shift = run_outputs("numpy", None, frames, params.geometry(shape, vertical_range=vertical_range),
                             confidence=True)
    without = run_outputs("numpy", None, frames, params.geometry(shape), confidence=True)
    # The first pair: the window moves 2 rows down and 3 pixels left, so the content 2 rows up and
    # 3 pixels right. Registered, every block inside finds the 3 pixels; unregistered, hardly any.
    assert reference_shifts(frames[:2], params.geometry(shape, vertical_range=vertical_range)) == [2]
    inside = (slice(0, -1), slice(1, -1))
    assert (with_shift[0].motion[inside] == 3).all()
    assert (without[0].motion[inside] == 3).mean() < 0.5


def opencl_devices() -> list[str]:
    import bbme

    return [n for n in bbme.backends() if n.startswith("opencl:")][:1]


@pytest.mark.parametrize("variant", ["naive", "tiled", "cpu", "pruned"])
@pytest.mark.parametrize("name", opencl_devices())
def test_registered_search_gpu_shaped_opencl(monkeypatch, name, variant):
    # The first OpenCL device's streams built as for a GPU, so PoCL runs the GPU-shaped kernels too.
    monkeypatch.setattr(get_backend(name), "kind", "gpu")
    for case in ("paper-640x480", "range-1"):
        check((name, variant), case, confidence=True)


@pytest.mark.parametrize("name", opencl_devices())
def test_opencl_registration_launches(name):
    geometry = Params().geometry((480, 640, 3), vertical_range=3)
    backend = get_backend(name)
    cpu = backend.open_stream(geometry, variant="cpu", confidence=True)
    tiled = backend.open_stream(geometry, variant="tiled", confidence=True)
    plain = backend.open_stream(Params().geometry((480, 640, 3)), variant="tiled", confidence=True)
    try:
        names = {variant: {launch.kernel.function_name for launch in stream.launches()}
                 for variant, stream in (("cpu", cpu), ("tiled", tiled), ("plain", plain))}
        # The cpu variant reads the previous rows at the shift: no moved copy, and on a CPU device the
        # rows' preprocessing, texture and sums in one launch.
        assert cpu.registration.registered is None and "register_rows" not in names["cpu"]
        assert "vertical_shift" in names["cpu"]
        assert ("frame_rows_cpu" in names["cpu"]) == (not cpu.is_gpu)  # a GPU runs the steps separately
        assert tiled.registration.registered is not None
        assert {"row_sums", "vertical_shift", "register_rows"} <= names["tiled"]
        assert plain.registration is None and not names["plain"] & {"row_sums", "vertical_shift", "register_rows"}
        # The moved copy and the sums are device memory the stream counts.
        g = geometry
        extra = tiled.memory()["device"] - plain.memory()["device"]
        assert extra == 2 * 4 * g.searched_rows + 4 + g.proc_height * tiled.pitch
    finally:
        for stream in (cpu, tiled, plain):
            stream.close()
