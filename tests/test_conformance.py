"""Conformance: every kernel backend and variant equals the NumPy reference bit for bit.

Each test body runs once on the reference and once on the device and compares
every output exactly: values, dtype and shape. Errors are compared too: a bad
input must raise the same exception, with the same message, everywhere.
"""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import bbme
from bbme.synthetic import SyntheticClip, textured_image

from conftest import required_backends

MAP_FIELDS = ("motion", "cost", "mask", "motion_image")
SMALL_FIELDS = ("histogram", "projection", "column_top", "column_bottom")


def assert_same_array(name, ref, dev):
    assert isinstance(dev, np.ndarray), f"{name}: expected ndarray, got {type(dev).__name__}"
    assert dev.dtype == ref.dtype, f"{name}: dtype {dev.dtype} != reference {ref.dtype}"
    assert dev.shape == ref.shape, f"{name}: shape {dev.shape} != reference {ref.shape}"
    if not np.array_equal(dev, ref):
        where = np.argwhere(dev != ref)
        first = tuple(where[0])
        raise AssertionError(
            f"{name}: {len(where)} of {ref.size} elements differ; first at {first}: "
            f"device {dev[first]!r} != reference {ref[first]!r}"
        )


def assert_same_result(ref: bbme.Result, dev: bbme.Result, maps: bool = True):
    assert dev.frame_index == ref.frame_index
    assert type(dev.threshold) is int and dev.threshold == ref.threshold, (dev.threshold, ref.threshold)
    for name in SMALL_FIELDS + (MAP_FIELDS if maps else ()):
        assert_same_array(name, getattr(ref, name), getattr(dev, name))
    if not maps:
        for name in MAP_FIELDS:
            assert getattr(dev, name) is None, f"{name} came back although maps=False"
    assert dev.obstacles == ref.obstacles
    # The host stages are shared code: from equal maps, equal findings (exactly, floats included).
    assert dev.detections == ref.detections and dev.tracks == ref.tracks and dev.steering == ref.steering
    if ref.valid is not None and maps:
        assert_same_array("valid", ref.valid, dev.valid)
        for name in ("second", "texture", "vertical_texture"):
            assert_same_array(name, getattr(ref, name), getattr(dev, name))


@pytest.fixture(params=["paper", "default"])
def preset(request):
    """The tests that take it run once per preset: the paper's rule, and the default's stages."""
    return request.param


def run_stream(frames, backend, variant=None, preset="paper", **params):
    detector = bbme.Detector(backend=backend, variant=variant, preset=preset, **params)
    results = [detector.process(f) for f in frames]
    assert results[0] is None
    return results[1:]


def check_stream(engine, frames, **params):
    backend, variant = engine
    ref = run_stream(frames, "numpy", **params)
    dev = run_stream(frames, backend, variant, **params)
    for r, d in zip(ref, dev):
        assert d.backend == backend or d.backend.startswith(backend)
        assert d.variant == variant
        assert_same_result(r, d, maps=params.get("maps", True))
    return ref


def random_frames(rng, count, shape):
    return [rng.integers(0, 256, shape, dtype=np.uint8) for _ in range(count)]


def shifted_sequence(shape, shifts, seed=0):
    """Frames of one texture, each shifted horizontally by the cumulative ``shifts`` (px)."""
    rng = np.random.default_rng(seed)
    height, width = shape[:2]
    total = sum(abs(s) for s in shifts)
    canvas = textured_image(height, width + 2 * total + 1, rng)
    if len(shape) == 2:
        canvas = canvas[..., 1]
    frames, x = [], total
    for s in [0] + list(shifts):
        x -= s  # content moving right by s means the window moves left
        frames.append(np.ascontiguousarray(canvas[:, x:x + width]))
    return frames


def test_required_backends_are_available():
    missing = {n: bbme.unavailable().get(n, "not listed") for n in required_backends() if n not in bbme.backends()}
    assert not missing, f"backends required here cannot run: {missing}"


def test_every_kernel_backend_has_variants():
    for name in bbme.backends():
        assert bbme.variants(name), name


# -- geometry edge cases ----------------------------------------------------------------------

EDGE_CASES = {
    "paper-640x480": dict(shape=(480, 640, 3), block_size=8, search_range=16, scale=2),
    "not-multiple-grey": dict(shape=(61, 83), block_size=8, search_range=5, scale=2),
    "not-multiple-scale3": dict(shape=(50, 71, 3), block_size=4, search_range=6, scale=3),
    "range-wider-than-frame": dict(shape=(26, 24), block_size=8, search_range=40, scale=1),
    "block-1": dict(shape=(13, 17), block_size=1, search_range=3, scale=1),
    "range-0": dict(shape=(40, 48, 3), block_size=8, search_range=0, scale=1),
    "one-block": dict(shape=(8, 8), block_size=8, search_range=4, scale=1),
    "odd-block": dict(shape=(45, 100), block_size=7, search_range=9, scale=1),
    "large-block": dict(shape=(70, 200), block_size=32, search_range=20, scale=1),
}


@pytest.mark.parametrize("case", list(EDGE_CASES), ids=list(EDGE_CASES))
def test_random_frames(engine, case, preset):
    params = dict(EDGE_CASES[case])
    shape = params.pop("shape")
    # A seed from the case's name that every process agrees on (hash() of a str differs per process).
    frames = random_frames(np.random.default_rng(zlib.crc32(case.encode())), 3, shape)
    check_stream(engine, frames, preset=preset, **params)


@pytest.mark.parametrize("level", [(0, 0), (128, 128), (7, 200), (255, 0)])
def test_flat_frames_all_ties(engine, level):
    frames = [np.full((48, 64), v, np.uint8) for v in level] + [np.full((48, 64), level[0], np.uint8)]
    ref = check_stream(engine, frames, block_size=8, search_range=6, scale=1)
    # Every candidate ties on a flat pair: the tie-break must choose motion 0 everywhere.
    assert all(not r.motion.any() for r in ref)


@pytest.mark.parametrize("shift", [-7, -3, -1, 1, 2, 5, 12])
def test_known_shift(engine, shift):
    frames = shifted_sequence((96, 160), [shift, shift])
    ref = check_stream(engine, frames, block_size=8, search_range=16, scale=1)
    inner = ref[0].motion[:, 2:-2]
    assert np.mean(inner == shift) > 0.95, "the reference must recover a whole-frame shift"


def test_synthetic_clip_paper_setting(engine, preset):
    clip = SyntheticClip(6, seed=3)
    ref = check_stream(engine, list(clip), preset=preset, block_size=8, search_range=16, scale=2, fps=25.0)
    assert any(r.obstacles for r in ref)


def test_maps_off(engine, preset):
    clip = SyntheticClip(3, height=120, width=160, seed=5)
    check_stream(engine, list(clip), preset=preset, block_size=8, search_range=8, scale=1, maps=False)


def test_periodic_texture_tie_break(engine):
    # Period-2 stripes shifted by one pixel: offsets +1 and -1 both give SAD 0.
    row = np.tile(np.array([0, 90], np.uint8), 16)
    prev = np.tile(row, (8, 1))
    cur = np.roll(prev, 1, axis=1)
    ref = check_stream(engine, [prev, cur, prev], block_size=4, search_range=3, scale=1)
    assert (ref[0].motion[:, :-1] == -1).all()


@given(data=st.data())
@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_hypothesis_random_streams(engine, preset, data):
    # A few (S, R, scale) settings with any frame size: kernels compile once per setting.
    block_size, search_range, scale = data.draw(st.sampled_from([(8, 16, 2), (4, 3, 1), (1, 2, 1), (5, 0, 3), (6, 9, 1)]))
    min_side = block_size * scale
    height = data.draw(st.integers(min_side, min_side + 40))
    width = data.draw(st.integers(min_side, min_side + 60))
    colour = data.draw(st.booleans())
    shape = (height, width, 3) if colour else (height, width)
    seed = data.draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, shape, dtype=np.uint8)
    # Mix pure noise with a shifted copy so that both unique minima and ties occur.
    frames = [base, np.roll(base, data.draw(st.integers(-4, 4)), axis=1), rng.integers(0, 256, shape, dtype=np.uint8)]
    min_column_blocks = data.draw(st.integers(1, 3))
    check_stream(engine, frames, preset=preset, block_size=block_size, search_range=search_range, scale=scale,
                 min_column_blocks=min_column_blocks)


# -- other entry points -----------------------------------------------------------------------

def test_block_match_function(engine):
    backend, variant = engine
    rng = np.random.default_rng(11)
    prev = rng.integers(0, 256, (37, 90), dtype=np.uint8)
    cur = np.roll(prev, -3, axis=1)
    ref = bbme.block_match(prev, cur, block_size=6, search_range=7)
    dev = bbme.block_match(prev, cur, block_size=6, search_range=7, backend=backend, variant=variant)
    for name, r, d in zip(("motion", "cost"), ref, dev):
        assert_same_array(name, r, d)


def test_batch_of_streams(engine, preset):
    backend, variant = engine
    clips = [SyntheticClip(6, height=96, width=128, seed=s, pan=p) for s, p in ((1, 2), (2, -3), (3, 0))]
    frames = np.stack([np.stack(list(c)) for c in clips], axis=1)  # (time, stream, H, W, 3)
    params = dict(preset=preset, block_size=8, search_range=8, scale=1)
    dev = bbme.BatchDetector(streams=3, backend=backend, variant=variant, **params)
    assert dev.process(frames[0]) is None
    batched = [dev.process(batch) for batch in frames[1:]]
    # Each stream of the batch must equal that stream run alone through the reference.
    for s in range(3):
        alone = run_stream(list(frames[:, s]), "numpy", **params)
        for ref, results in zip(alone, batched):
            assert_same_result(ref, results[s])


def test_long_stream_memory_is_constant(engine):
    backend, variant = engine
    det = bbme.Detector(backend=backend, variant=variant, maps=False)
    clip = SyntheticClip(12, seed=9)
    det.process(clip[0])
    start = det.memory()
    for frame in list(clip)[1:]:
        det.process(frame)
    assert det.memory() == start
    assert start["device"] + start["host"] > 0


# -- errors: the same on the reference and on the device, and state untouched ----------------

BAD_FRAMES = {
    "float": np.zeros((48, 64), np.float32),
    "nan": np.full((48, 64), np.nan),
    "int16": np.zeros((48, 64), np.int16),
    "4-channels": np.zeros((48, 64, 4), np.uint8),
    "1-d": np.zeros(64, np.uint8),
    "4-d": np.zeros((1, 48, 64, 3), np.uint8),
    "list": [[0] * 64] * 48,
    "too-small": np.zeros((15, 15), np.uint8),
    "shape-change": np.zeros((48, 72), np.uint8),
}


def raised(fn):
    try:
        fn()
    except Exception as exc:  # noqa: BLE001 - the exception itself is compared
        return type(exc), str(exc)
    return None


@pytest.mark.parametrize("bad", list(BAD_FRAMES), ids=list(BAD_FRAMES))
def test_bad_frame_same_error_and_state_kept(engine, bad):
    backend, variant = engine
    rng = np.random.default_rng(4)
    f0, f1 = random_frames(rng, 2, (48, 64))
    outcomes = []
    for b, v in (("numpy", None), (backend, variant)):
        det = bbme.Detector(backend=b, variant=v, block_size=8, search_range=4, scale=1)
        det.process(f0)
        error = raised(lambda: det.process(BAD_FRAMES[bad]))
        assert error is not None and error[0] in (TypeError, ValueError), error
        outcomes.append((error, det.process(f1)))
    (ref_error, ref_result), (dev_error, dev_result) = outcomes
    assert dev_error == ref_error
    assert_same_result(ref_result, dev_result)


#: The order test_preloaded_frames feeds preloaded frames in, and the pairs (previous, current) it compares.
PRELOAD_ORDER = (1, 0, 3, 2)
PRELOAD_PAIRS = ((1, 0), (0, 3), (3, 2))


def preloaded_outputs(engine, *, confidence: bool, maps: bool):
    """A 4-frame clip preloaded on the device and searched out of order (PRELOAD_ORDER): (clip, geometry, outputs)."""
    from bbme.backends import get_backend
    from bbme.params import Params

    backend, variant = engine
    clip = np.stack(list(SyntheticClip(4, height=96, width=128, seed=8)))
    geometry = Params(block_size=8, search_range=8, scale=1).geometry(clip.shape[1:])
    stream = get_backend(backend).open_stream(geometry, variant=variant, batch=1, confidence=confidence)
    try:
        stream.preload(clip[:, None])
        outputs = []
        for k in PRELOAD_ORDER:
            stream.use_preloaded(k)
            stream.preprocess()
            if stream.primed:
                stream.match()
                stream.reduce()
                outputs.append(stream.download(maps=maps)[0])
            stream.primed = True
            stream.advance()
    finally:
        stream.close()
    return clip, geometry, outputs


def test_preloaded_frames(engine):
    # Frames kept on the device (preload / use_preloaded) give the same results as uploads.
    from bbme import reference

    clip, geometry, outputs = preloaded_outputs(engine, confidence=False, maps=True)
    for (a, b), out in zip(PRELOAD_PAIRS, outputs):
        ref = reference.process_pair(clip[a], clip[b], geometry)
        for name in ("motion", "cost", "histogram", "projection", "column_top", "column_bottom"):
            assert_same_array(name, ref[name], getattr(out, name))
        assert out.threshold == ref["threshold"]
