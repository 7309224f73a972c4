"""The opencv-stereobm comparison backend: settings, sign, grid sampling and the stream contract."""

from __future__ import annotations

import numpy as np
import pytest

import bbme
from bbme import reference
from bbme.backends import get_backend, resolve
from bbme.backends.stereobm import disparity_to_motion, stereobm_settings
from bbme.params import Params
from bbme.synthetic import textured_image

pytest.importorskip("cv2")


def _shifted_pair(shift: int, height: int = 240, width: int = 320, seed: int = 3, channels: int = 3):
    """(prev, cur) where cur's content is prev's moved right by ``shift`` pixels."""
    rng = np.random.default_rng(seed)
    wide = textured_image(height, width + 80, rng, channels=channels)
    if channels == 1:
        wide = wide[..., 0]
    prev = np.ascontiguousarray(wide[:, 40:40 + width])
    cur = np.ascontiguousarray(wide[:, 40 - shift:40 - shift + width])
    return prev, cur


def _run_pair(prev, cur, *, block_size=8, search_range=16, scale=1):
    backend = get_backend("opencv-stereobm")
    geometry = Params(block_size=block_size, search_range=search_range, scale=scale).geometry(prev.shape)
    stream = backend.open_stream(geometry)
    assert stream.run(prev[None], maps=True) is None
    return stream, stream.run(cur[None], maps=True)[0]


def test_backend_is_a_registered_comparison_engine():
    assert "opencv-stereobm" in bbme.backends()
    backend = get_backend("opencv-stereobm")
    assert backend.family == "opencv-stereobm" and backend.exact is False and backend.kind == "cpu"
    assert bbme.variants("opencv-stereobm") == ["stereobm"]
    # Not bit-exact, so "auto" never picks it.
    assert resolve("auto")[0].name != "opencv-stereobm"


@pytest.mark.parametrize("block_size, search_range", [(8, 16), (16, 32), (16, 64), (7, 3), (4, 0)])
def test_settings_cover_the_search_range(block_size, search_range):
    s = stereobm_settings(block_size, search_range, 240, 320)
    assert s["min_disparity"] == -search_range
    assert s["num_disparities"] % 16 == 0
    assert s["min_disparity"] + s["num_disparities"] - 1 >= search_range
    assert s["num_disparities"] - 16 < 2 * search_range + 1  # the smallest such multiple
    assert s["window"] % 2 == 1 and s["window"] >= 5
    assert s["window"] <= max(block_size, 5)


def test_settings_reject_frames_smaller_than_the_window():
    with pytest.raises(ValueError, match="at least 5x5"):
        stereobm_settings(4, 2, 4, 64)


@pytest.mark.parametrize("shift", [-11, -4, 0, 3, 9, 16])
def test_finds_a_whole_frame_shift(shift):
    prev, cur = _shifted_pair(shift)
    _, out = _run_pair(prev, cur)
    motion = out.motion
    close = np.abs(motion - shift) <= 1
    assert close.mean() >= 0.8, f"only {close.mean():.0%} of blocks within 1 of {shift}"
    # Away from the left and right edges (where StereoBM has no disparity) nearly every block is right.
    assert close[:, 5:-3].mean() >= 0.97


def test_sign_follows_the_reference_on_a_grey_pair():
    prev, cur = _shifted_pair(6, channels=1)
    _, out = _run_pair(prev, cur)
    ref_motion, ref_cost = reference.block_match(prev, cur, 8, 16)
    interior = (slice(None), slice(5, -3))
    assert np.median(out.motion[interior]) == np.median(ref_motion[interior]) == 6
    # The cost is the reference's SAD at StereoBM's motion.
    same = out.motion == ref_motion
    assert same.mean() > 0.8
    np.testing.assert_array_equal(out.cost[same], ref_cost[same])


def test_outputs_follow_the_contract():
    prev, cur = _shifted_pair(5, height=480, width=640)
    stream, out = _run_pair(prev, cur, scale=2)
    g = stream.geometry
    assert out.motion.dtype == np.int32 and out.motion.shape == g.grid_shape
    assert out.cost.dtype == np.int32 and out.cost.shape == g.grid_shape
    assert out.mask.dtype == np.bool_ and out.motion_image.dtype == np.uint8
    assert out.histogram.dtype == np.int32 and out.histogram.shape == (g.search_range + 1,)
    assert isinstance(out.threshold, int)
    for name in ("projection", "column_top", "column_bottom"):
        value = getattr(out, name)
        assert value.dtype == np.int32 and value.shape == (g.grid_width,)
    assert np.abs(out.motion).max() <= g.search_range
    # Steps 5-8 are the reference's, applied to StereoBM's motion field.
    expected = reference.reduce(out.motion, g.search_range)
    for key in ("histogram", "mask", "motion_image", "projection", "column_top", "column_bottom"):
        np.testing.assert_array_equal(getattr(out, key), expected[key])
    assert out.threshold == expected["threshold"]
    without = stream.run(cur[None], maps=False)[0]
    assert without.motion is None and without.cost is None and without.mask is None


def test_batch_streams_are_independent():
    pairs = [_shifted_pair(s, seed=20 + s) for s in (-6, 4)]
    geometry = Params(block_size=8, search_range=16, scale=1).geometry(pairs[0][0].shape)
    stream = get_backend("opencv-stereobm").open_stream(geometry, batch=2)
    stream.run(np.stack([p for p, _ in pairs]))
    outs = stream.run(np.stack([c for _, c in pairs]))
    assert [int(np.median(o.motion[:, 5:-3])) for o in outs] == [-6, 4]
    assert stream.memory()["host"] > 0


def test_invalid_and_out_of_range_disparities_become_zero():
    s, r, gh, gw, width = 8, 4, 1, 4, 32
    disparity = np.zeros((8, width), np.int16)
    centres = [s // 2 + j * s for j in range(gw)]
    disparity[s // 2, centres] = [(-r - 1) * 16,  # StereoBM's invalid marker
                                  2 * 16 + 8,     # 2.5 rounds half up to 3
                                  (r + 3) * 16,   # beyond R: outside the reference's range
                                  -(r * 16)]      # -4: candidate at x0 + 4 = 28 ends past the frame
    motion = disparity_to_motion(disparity, s, r, gh, gw, width)
    np.testing.assert_array_equal(motion, [[0, 3, 0, 0]])
    disparity[s // 2, centres[3]] = -2 * 16  # -2: candidate 26..33 still leaves the 32-wide frame
    assert disparity_to_motion(disparity, s, r, gh, gw, width)[0, 3] == 0
    disparity[s // 2, centres[2]] = -3 * 16 - 7  # -3.44 rounds to -3: candidate 19..26 fits
    assert disparity_to_motion(disparity, s, r, gh, gw, width)[0, 2] == -3


def test_detector_finds_a_walker_with_stereobm():
    from bbme.synthetic import SyntheticClip

    clip = SyntheticClip(6, pan=2, seed=4)
    detector = bbme.Detector(backend="opencv-stereobm")
    results = [detector.process(frame) for frame in clip]
    last = results[-1]
    assert last is not None and last.backend == "opencv-stereobm" and last.variant == "stereobm"
    boxes = clip.boxes(len(clip) - 1)
    assert last.obstacles, "no obstacle found"
    best = last.obstacles[0]
    assert any(best.x0 < x1 and x0 < best.x1 for x0, _, x1, _ in boxes), (best, boxes)


@pytest.mark.parametrize("maps", [True, False])
def test_confidence_stream_returns_the_reference_runner_up_and_texture_of_its_own_match(maps):
    # Not bit-exact with the kernels: the runner-up and the texture are the reference's functions
    # of StereoBM's own processed frames and motion field.
    prev, cur = _shifted_pair(5, height=120, width=200)
    geometry = Params(block_size=8, search_range=16, scale=2).geometry(prev.shape)
    stream = get_backend("opencv-stereobm").open_stream(geometry, confidence=True)
    assert stream.run(prev[None], maps=maps) is None
    out = stream.run(cur[None], maps=maps)[0]
    previous, current = stream._current, stream._previous  # swapped by the run's advance
    motion = out.motion
    assert motion is not None and out.cost is not None and (out.mask is not None) == maps
    np.testing.assert_array_equal(out.second, reference.runner_up(previous[0], current[0], motion, 8, 16))
    np.testing.assert_array_equal(out.texture, reference.texture(current[0], 8))
    assert out.second.dtype == out.texture.dtype == np.int32 and out.second.shape == geometry.grid_shape
    # A textured pan: the winner is unique wherever StereoBM found it.
    inner = (slice(None), slice(5, -3))
    assert (out.second[inner] > out.cost[inner]).mean() > 0.9
