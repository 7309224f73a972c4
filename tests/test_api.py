"""The public API: parameters, validation before any work, backend selection, streaming."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import bbme
from bbme.backends import FAMILIES, resolve
from bbme.synthetic import SyntheticClip


@pytest.mark.parametrize("name, value, error, words", [
    ("block_size", 0, ValueError, ["block_size", ">= 1", "0"]),
    ("block_size", -8, ValueError, ["block_size", "-8"]),
    ("block_size", 8.0, TypeError, ["block_size", "integer", "float"]),
    ("block_size", "8", TypeError, ["block_size", "str"]),
    ("block_size", True, TypeError, ["block_size", "bool"]),
    ("search_range", -1, ValueError, ["search_range", ">= 0", "-1"]),
    ("search_range", 2.5, TypeError, ["search_range", "float"]),
    ("scale", -1, ValueError, ["scale", ">= 0", "-1"]),
    ("scale", 65, ValueError, ["scale", "<= 64", "65"]),
    ("scale", None, TypeError, ["scale", "NoneType"]),
    ("min_column_blocks", 0, ValueError, ["min_column_blocks"]),
])
def test_bad_parameters(name, value, error, words):
    with pytest.raises(error) as info:
        bbme.Detector(backend="numpy", **{name: value})
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize("width, scale", [(640, 2), (360, 1), (639, 1), (854, 2), (959, 2), (960, 3), (1280, 4),
                                          (1920, 6), (100, 1)])
def test_the_default_scale_keeps_320_pixels_across(width, scale):
    assert bbme.Params().scale == bbme.params.AUTO_SCALE
    geometry = bbme.Params().geometry((240, width, 3))
    assert geometry.scale == scale == bbme.params.auto_scale(width)
    assert bbme.Params(scale=5).geometry((240, width)).scale == 5, "an explicit scale is kept"


def test_numpy_integer_parameters_are_accepted():
    det = bbme.Detector(backend="numpy", block_size=np.int64(4), search_range=np.int32(2), scale=np.uint8(1))
    assert det.params.block_size == 4 and type(det.params.block_size) is int


@pytest.mark.parametrize("backend, error, words", [
    ("nonsense", ValueError, ["backend", "'nonsense'", "numpy", "warp", "opencl"]),
    (3, TypeError, ["backend", "int"]),
    ("numpy:1", ValueError, ["numpy", "numpy:1"]),
])
def test_bad_backend(backend, error, words):
    with pytest.raises(error) as info:
        bbme.Detector(backend=backend)
    for word in words:
        assert word in str(info.value)


def test_bad_variant():
    with pytest.raises(ValueError, match=r"variant must be one of \['reference'\].*'fast'"):
        bbme.Detector(backend="numpy", variant="fast")


@pytest.mark.parametrize("frame, error, words", [
    (np.zeros((48, 64), np.float64), TypeError, ["frame", "uint8", "float64"]),
    (np.full((48, 64), np.inf, np.float32), ValueError, ["frame", "NaN or infinite"]),
    (np.zeros((48, 64, 2), np.uint8), ValueError, ["frame", "3 channels", "(48, 64, 2)"]),
    (np.zeros(64, np.uint8), ValueError, ["frame", "2-dimensional", "1 dimensions"]),
    ("frame.png", TypeError, ["frame", "numpy.ndarray", "str"]),
    (np.zeros((7, 200), np.uint8), ValueError, ["frame", "8x8 block", "scale=1", "7x200"]),
    (np.zeros((15, 700), np.uint8), ValueError, ["frame", "8x8 block", "scale=2", "15x700"]),
])
def test_bad_frames(frame, error, words):
    det = bbme.Detector(backend="numpy")
    with pytest.raises(error) as info:
        det.process(frame)
    for word in words:
        assert word in str(info.value)
    assert det.frame_index == 0 and det.geometry is None


def test_shape_change_mid_stream_is_rejected_and_state_kept():
    clip = SyntheticClip(3, height=96, width=128)
    det = bbme.Detector(backend="numpy", scale=1)
    det.process(clip[0])
    with pytest.raises(ValueError, match=r"shape \(96, 128, 3\), got \(96, 128\)"):
        det.process(clip[1][..., 0].copy())
    result = det.process(clip[1])
    assert result.frame_index == 1
    again = bbme.Detector(backend="numpy", scale=1)
    again.process(clip[0])
    assert np.array_equal(again.process(clip[1]).motion, result.motion)


def test_reset_starts_a_new_stream_of_any_size():
    det = bbme.Detector(backend="numpy", scale=1)
    det.process(np.zeros((32, 32), np.uint8))
    det.reset()
    assert det.process(np.zeros((40, 48), np.uint8)) is None
    assert det.process(np.zeros((40, 48), np.uint8)).motion.shape == (5, 6)


def test_result_fields():
    clip = SyntheticClip(2, seed=1)
    det = bbme.Detector(backend="numpy")
    assert det.process(clip[0]) is None
    r = det.process(clip[1])
    assert r.frame_index == 1 and r.backend == "numpy" and r.variant == "reference"
    assert r.motion.shape == (30, 40) and r.motion.dtype == np.int32
    assert r.cost.dtype == np.int32 and r.mask.dtype == bool and r.motion_image.dtype == np.uint8
    assert r.histogram.shape == (17,) and r.histogram.sum() == 30 * 40
    assert r.projection.shape == (40,) and type(r.threshold) is int
    assert r.frame_shape == (480, 640, 3) and r.frame_width == 640
    for o in r.obstacles:
        assert 0 <= o.x0 < o.x1 <= 640 and 0 <= o.y0 < o.y1 <= 480
    areas = [o.area for o in r.obstacles]
    assert areas == sorted(areas, reverse=True)


def test_batch_detector_validation():
    det = bbme.BatchDetector(streams=2, backend="numpy", scale=1)
    with pytest.raises(ValueError, match=r"streams=2"):
        det.process(np.zeros((3, 32, 32), np.uint8))
    with pytest.raises(TypeError, match="uint8"):
        det.process(np.zeros((2, 32, 32), np.float32))
    with pytest.raises(TypeError, match="streams"):
        bbme.BatchDetector(streams=1.5, backend="numpy")


def test_block_match_validation():
    a = np.zeros((16, 16), np.uint8)
    with pytest.raises(ValueError, match=r"cur must have the shape of prev \(16, 16\), got \(16, 24\)"):
        bbme.block_match(a, np.zeros((16, 24), np.uint8), block_size=4, search_range=2)
    with pytest.raises(ValueError, match=r"prev must be a grey"):
        bbme.block_match(np.zeros((16, 16, 3), np.uint8), a, block_size=4, search_range=2)
    with pytest.raises(TypeError, match="block_size"):
        bbme.block_match(a, a, block_size=None, search_range=2)


def test_backends_listing():
    names = bbme.backends()
    assert "numpy" in names
    reasons = bbme.unavailable()
    assert all(isinstance(k, str) and isinstance(v, str) and v for k, v in reasons.items())
    for name in names:
        assert name.split(":")[0] in FAMILIES
        assert name not in reasons


def test_auto_says_which_and_warns_on_cpu():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        backend, note = resolve("auto")
    if backend.kind == "gpu":
        assert note is None
    else:
        assert note and "CPU" in note and backend.name in note
        # One line, each GPU backend's reason cut to its first clause (`bbme backends` gives them whole).
        assert "\n" not in note and all(why.split(" (")[0].split("; ")[0] in note
                                        for name, why in bbme.unavailable().items()
                                        if name.split(":")[0] in ("warp", "opencl"))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        det = bbme.Detector()
    assert det.backend == backend.name
    if backend.kind != "gpu":
        assert any(issubclass(w.category, RuntimeWarning) and "CPU" in str(w.message) for w in caught)
