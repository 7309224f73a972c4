"""Conformance of confidence streams: every kernel backend and variant equals the reference bit for bit.

A confidence stream (``open_stream(..., confidence=True)``) also returns each
block's runner-up cost ``second``, its ``texture`` and ``vertical_texture`` (docs/ALGORITHM.md steps
4b and 4c). As in tests/test_conformance.py, each test body runs once on the
reference stream and once on the device stream and compares every output
exactly: values, dtype and shape.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bbme import reference
from bbme.backends import get_backend
from bbme.params import Params
from bbme.synthetic import SyntheticClip

from test_conformance import (EDGE_CASES, PRELOAD_PAIRS, SMALL_FIELDS, assert_same_array, preloaded_outputs,
                              random_frames, shifted_sequence)

CONFIDENCE_FIELDS = ("motion", "cost", "second", "texture", "vertical_texture")
MAP_ONLY_FIELDS = ("mask", "motion_image")
NONE = reference.NO_RUNNER_UP


def one_stream(frames) -> np.ndarray:
    """A list of frames (H, W[, 3]) as the inputs of a stream of one: (T, 1, H, W[, 3])."""
    return np.stack(frames)[:, None]


def run_outputs(backend, variant, frames, *, maps=True, confidence=True, **params):
    """The StepOutputs of every frame after the first, per stream: frames is (T, batch, H, W[, 3])."""
    geometry = Params(**params).geometry(frames.shape[2:])
    stream = get_backend(backend).open_stream(geometry, variant=variant, batch=frames.shape[1],
                                              confidence=confidence)
    try:
        outputs = [stream.run(f, maps=maps) for f in frames]
    finally:
        stream.close()
    assert outputs[0] is None
    return outputs[1:]


def assert_same_outputs(ref, dev, *, maps):
    assert type(dev.threshold) is int and dev.threshold == ref.threshold, (dev.threshold, ref.threshold)
    for name in SMALL_FIELDS + CONFIDENCE_FIELDS + (MAP_ONLY_FIELDS if maps else ()):
        assert_same_array(name, getattr(ref, name), getattr(dev, name))
    if not maps:
        for name in MAP_ONLY_FIELDS:
            assert getattr(dev, name) is None, f"{name} came back although maps=False"


def check_confidence(engine, frames, *, maps=True, **params):
    """Run (T, batch, ...) frames through the reference and ``engine``; the reference's outputs."""
    ref = run_outputs("numpy", None, frames, maps=maps, **params)
    dev = run_outputs(*engine, frames, maps=maps, **params)
    for ref_frame, dev_frame in zip(ref, dev):
        for r, d in zip(ref_frame, dev_frame):
            assert_same_outputs(r, d, maps=maps)
    return [frame[0] for frame in ref] if frames.shape[1] == 1 else ref


CONFIDENCE_CASES = dict(EDGE_CASES, **{
    "range-1": dict(shape=(24, 80), block_size=4, search_range=1, scale=1),
    "range-1-bgr": dict(shape=(30, 50, 3), block_size=5, search_range=1, scale=2),
})


@pytest.mark.parametrize("case", list(CONFIDENCE_CASES), ids=list(CONFIDENCE_CASES))
def test_random_frames(engine, case):
    params = dict(CONFIDENCE_CASES[case])
    shape = params.pop("shape")
    frames = random_frames(np.random.default_rng(len(case) * 7 + 1), 3, shape)
    ref = check_confidence(engine, one_stream(frames), **params)
    for out in ref:
        if params["search_range"] == 0:
            # One candidate: no runner-up anywhere.
            assert (out.second == NONE).all()
        if params["search_range"] == 1:
            # Of -1, 0, +1 only the winner's far side is more than a pixel away: none when it is 0.
            assert (out.second[out.motion == 0] == NONE).all()


@pytest.mark.parametrize("level", [(0, 0), (128, 128), (7, 200), (255, 0)])
def test_flat_frames_all_ties(engine, level):
    frames = [np.full((48, 64), v, np.uint8) for v in level] + [np.full((48, 64), level[0], np.uint8)]
    ref = check_confidence(engine, one_stream(frames), block_size=8, search_range=6, scale=1)
    for out in ref:
        # Every candidate ties: motion 0 and a runner-up as good as the winner; no texture.
        assert not out.motion.any() and not out.texture.any() and not out.vertical_texture.any()
        assert (out.second == out.cost).all()


@pytest.mark.parametrize("shift", [-7, -1, 2, 12])
def test_known_shift(engine, shift):
    frames = shifted_sequence((96, 160), [shift, shift])
    ref = check_confidence(engine, one_stream(frames), block_size=8, search_range=16, scale=1)
    inner = (slice(None), slice(2, -2))
    assert np.mean(ref[0].motion[inner] == shift) > 0.95
    # A textured exact match is unique: the runner-up is far worse than the winner.
    assert np.mean(ref[0].second[inner] > ref[0].cost[inner] + ref[0].texture[inner] // 4) > 0.9


@pytest.mark.parametrize("period, shift", [(4, 1), (5, -2), (3, 1)])
def test_repeating_pattern_runner_up_equals_winner(engine, period, shift):
    # A texture of period P repeats every candidate P apart: the runner-up matches as well as the winner.
    rng = np.random.default_rng(period)
    row = rng.integers(0, 256, period, dtype=np.uint8)
    prev = np.tile(np.tile(row, 96 // period + 1)[:96], (16, 1))
    cur = np.roll(prev, shift, axis=1)
    ref = check_confidence(engine, one_stream([prev, cur, prev]), block_size=4, search_range=7, scale=1)
    inner = (slice(None), slice(2, -2))
    assert (ref[0].cost[inner] == 0).all() and (ref[0].second[inner] == 0).all()


@given(data=st.data())
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_hypothesis_random_streams(engine, data):
    block_size, search_range, scale = data.draw(st.sampled_from([(8, 16, 2), (4, 3, 1), (1, 2, 1), (5, 1, 3), (6, 9, 1)]))
    min_side = block_size * scale
    height = data.draw(st.integers(min_side, min_side + 40))
    width = data.draw(st.integers(min_side, min_side + 60))
    shape = (height, width, 3) if data.draw(st.booleans()) else (height, width)
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    base = rng.integers(0, 256, shape, dtype=np.uint8)
    # Noise, a shifted copy (unique minima) and a coarse texture (ties, near-ties).
    coarse = rng.integers(0, 4, shape, dtype=np.uint8) * 60
    frames = [base, np.roll(base, data.draw(st.integers(-4, 4)), axis=1), coarse, rng.integers(0, 256, shape, dtype=np.uint8)]
    check_confidence(engine, one_stream(frames), maps=data.draw(st.booleans()), block_size=block_size,
                     search_range=search_range, scale=scale)


def test_batch_of_streams(engine):
    clips = [SyntheticClip(4, height=96, width=128, seed=s, pan=p) for s, p in ((1, 2), (2, -3), (3, 0))]
    frames = np.stack([np.stack(list(c)) for c in clips], axis=1)  # (time, stream, H, W, 3)
    params = dict(block_size=8, search_range=8, scale=1)
    batched = run_outputs(*engine, frames, **params)
    for s in range(3):
        alone = run_outputs("numpy", None, frames[:, s:s + 1], **params)
        for ref, dev in zip(alone, batched):
            assert_same_outputs(ref[0], dev[s], maps=True)


def test_maps_switch(engine):
    # Without the maps a confidence stream still brings back motion, cost, runner-up and texture.
    frames = one_stream(list(SyntheticClip(4, height=120, width=160, seed=5)))
    params = dict(block_size=8, search_range=8, scale=1)
    check_confidence(engine, frames, maps=False, **params)
    with_maps = run_outputs(*engine, frames, maps=True, **params)
    without = run_outputs(*engine, frames, maps=False, **params)
    for a, b in zip(with_maps, without):
        for name in CONFIDENCE_FIELDS + SMALL_FIELDS:
            assert_same_array(name, getattr(a[0], name), getattr(b[0], name))


def test_paper_stream_results_unchanged_by_confidence(engine):
    # The same frames through a paper stream and a confidence stream: every output of the paper
    # stream is the same, and only the confidence stream returns the runner-up and texture.
    frames = one_stream(list(SyntheticClip(5, height=96, width=160, seed=12)))
    params = dict(block_size=8, search_range=16, scale=1)
    paper = run_outputs(*engine, frames, confidence=False, **params)
    confident = run_outputs(*engine, frames, **params)
    for p, c in zip(paper, confident):
        assert p[0].second is None and p[0].texture is None and p[0].vertical_texture is None
        assert c[0].threshold == p[0].threshold
        for name in SMALL_FIELDS + ("motion", "cost") + MAP_ONLY_FIELDS:
            assert_same_array(name, getattr(p[0], name), getattr(c[0], name))


def test_preloaded_frames(engine):
    # Frames kept on the device (preload / use_preloaded) give the same results as the reference.
    clip, geometry, outputs = preloaded_outputs(engine, confidence=True, maps=False)
    for (a, b), out in zip(PRELOAD_PAIRS, outputs):
        prev, cur = (reference.preprocess(clip[i], geometry.scale) for i in (a, b))
        motion, cost = reference.block_match(prev, cur, 8, 8)
        assert_same_array("motion", motion, out.motion)
        assert_same_array("cost", cost, out.cost)
        assert_same_array("second", reference.runner_up(prev, cur, motion, 8, 8), out.second)
        assert_same_array("texture", reference.texture(cur, 8), out.texture)
        assert_same_array("vertical_texture", reference.vertical_texture(cur, 8), out.vertical_texture)
        assert out.mask is None and out.motion_image is None
