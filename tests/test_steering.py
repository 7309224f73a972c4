"""Steering into free space: the documented rule, its examples, and its invariants."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import bbme
from bbme import Decision, Obstacle, Steering, steer
from bbme.steering import free_intervals
from bbme.synthetic import SyntheticClip


def boxes(*spans):
    return [Obstacle(x0, 10, x1, 200) for x0, x1 in spans]


# The table of docs/STEERING.md: W = 640, path_width = 0.3.
DOC_EXAMPLES = [
    ([], ((0, 640),), "straight", (0, 640), 0),
    ([(0, 200)], ((200, 640),), "straight", (200, 640), 0),
    ([(250, 400)], ((0, 250), (400, 640)), "left", (0, 250), -166),
    ([(200, 300)], ((0, 200), (300, 640)), "right", (300, 640), 76),
    ([(100, 300), (350, 600)], ((0, 100), (300, 350), (600, 640)), "stop", None, 0),
]


@pytest.mark.parametrize("spans, free, decision, target, offset", DOC_EXAMPLES)
def test_documented_examples(spans, free, decision, target, offset):
    s = steer(boxes(*spans), 640)
    assert s.free == free
    assert s.decision == decision and isinstance(s.decision, Decision)
    assert s.target == target
    assert s.offset == offset
    assert s.path_width == 192 and s.frame_width == 640


def test_decision_is_a_string_enum():
    assert Decision.LEFT == "left" and str(Decision.STOP) == "stop"
    assert {d.value for d in Decision} == {"straight", "left", "right", "stop"}


def test_steering_is_frozen_and_serialisable():
    s = steer(boxes((250, 400)), 640)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.decision = Decision.STOP
    assert s.as_dict() == {"decision": "left", "free": [[0, 250], [400, 640]], "target": [0, 250], "offset": -166}
    assert isinstance(s, Steering)


def test_margin_widens_obstacles():
    # 0..200 leaves the band 224..416 free; 32 px of clearance makes it touch 232 > 224.
    assert steer(boxes((0, 200)), 640).decision == "straight"
    s = steer(boxes((0, 200)), 640, margin=0.05)
    assert s.free == ((232, 640),)
    assert (s.decision, s.offset) == ("right", 8)


def test_overlapping_and_out_of_frame_obstacles_merge_and_clip():
    assert free_intervals(boxes((100, 200), (150, 260), (260, 300), (600, 900)), 640) == ((0, 100), (300, 600))
    assert free_intervals(boxes((-50, 40)), 640) == ((40, 640),)
    assert free_intervals(boxes((700, 800)), 640) == ((0, 640),)


def test_ties_go_to_the_wider_interval_then_left():
    # A centred obstacle: both sides need the same shift and are equally wide -> left.
    s = steer(boxes((270, 370)), 640)
    assert s.free == ((0, 270), (370, 640))
    assert (s.decision, s.offset) == ("left", -146) and s.target == (0, 270)
    # The band's left edge moves 224 -> 32 or 224 -> 416: the same shift, equally wide sides -> left.
    s = steer(boxes((224, 416)), 640)
    assert (s.decision, s.offset) == ("left", -192)
    # The same shifts, but now the left interval (20..224) is narrower than the right (416..640).
    s = steer(boxes((10, 20), (224, 416)), 640)
    assert s.free == ((0, 10), (20, 224), (416, 640))
    assert (s.decision, s.target) == ("right", (416, 640))


def test_full_width_path():
    assert steer([], 100, path_width=1.0).decision == "straight"
    assert steer(boxes((99, 100)), 100, path_width=1.0).decision == "stop"


def test_steer_from_a_result_of_the_detector():
    clip = SyntheticClip(3, height=240, width=320)
    det = bbme.Detector(backend="numpy", preset="paper", block_size=8, search_range=8)
    det.process(clip[0])
    result = det.process(clip[1])
    assert result.obstacles, "the generated walkers should be detected"
    from_result = steer(result)
    assert from_result == steer(result.obstacles, 320)
    assert steer(result, 320) == from_result
    with pytest.raises(ValueError, match="frame_width must match"):
        steer(result, 640)


@pytest.mark.parametrize("kwargs, exc, pattern", [
    ({"path_width": 0.0}, ValueError, "path_width"),
    ({"path_width": 1.5}, ValueError, "path_width"),
    ({"path_width": math.nan}, ValueError, "path_width"),
    ({"path_width": "wide"}, TypeError, "path_width"),
    ({"margin": -0.1}, ValueError, "margin"),
    ({"margin": True}, TypeError, "margin"),
])
def test_bad_options_name_the_parameter(kwargs, exc, pattern):
    with pytest.raises(exc, match=pattern):
        steer([], 640, **kwargs)


def test_bad_inputs_name_the_parameter():
    with pytest.raises(TypeError, match="frame_width is required"):
        steer(boxes((0, 10)))
    with pytest.raises(ValueError, match="frame_width"):
        steer([], 0)
    with pytest.raises(TypeError, match="frame_width"):
        steer([], 640.0)
    with pytest.raises(TypeError, match=r"obstacles\[1\]"):
        steer([Obstacle(0, 0, 8, 8), (0, 0, 8, 8)], 640)
    with pytest.raises(TypeError, match="obstacles"):
        steer("boxes", 640)


@settings(max_examples=200, deadline=None)
@given(width=st.integers(1, 400),
       spans=st.lists(st.tuples(st.integers(-50, 450), st.integers(1, 200)), max_size=6),
       path_width=st.floats(0.01, 1.0), margin=st.floats(0.0, 0.2))
def test_rule_against_a_column_by_column_model(width, spans, path_width, margin):
    obstacles = [Obstacle(x0, 0, x0 + w, 10) for x0, w in spans]
    s = steer(obstacles, width, path_width=path_width, margin=margin)

    # Free columns, one by one.
    m = int(round(margin * width))
    blocked = np.zeros(width, bool)
    for o in obstacles:
        blocked[max(0, o.x0 - m):max(0, min(width, o.x1 + m))] = True
    runs, x = [], 0
    while x < width:
        if blocked[x]:
            x += 1
            continue
        start = x
        while x < width and not blocked[x]:
            x += 1
        runs.append((start, x))
    assert s.free == tuple(runs)

    need = min(width, max(1, math.ceil(path_width * width)))
    assert s.path_width == need
    band = (width - need) // 2
    # Every band position that fits in free space, with its shift from straight ahead.
    fits = [p - band for p in range(width - need + 1) if not blocked[p:p + need].any()]
    if not fits:
        assert s.decision == "stop" and s.target is None and s.offset == 0
        return
    best = min(abs(f) for f in fits)
    assert abs(s.offset) == best
    assert not blocked[band + s.offset: band + s.offset + need].any()
    assert s.target[0] <= band + s.offset and band + s.offset + need <= s.target[1]
    expected = "straight" if s.offset == 0 else ("left" if s.offset < 0 else "right")
    assert s.decision == expected
