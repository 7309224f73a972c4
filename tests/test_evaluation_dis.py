"""The opencv-dis comparison backend: registration, the sign on a known shift, rounding and clipping."""

from __future__ import annotations

import numpy as np
import pytest

import bbme
from bbme import reference
from bbme.backends import get_backend, resolve
from bbme.backends.dis import flow_to_motion
from bbme.params import Params
from bbme.synthetic import SyntheticClip, textured_image


def _shifted_pair(shift: int, height: int = 240, width: int = 320, seed: int = 3):
    """(prev, cur) grey frames where cur's content is prev's moved right by ``shift`` pixels."""
    wide = textured_image(height, width + 80, np.random.default_rng(seed), channels=1)[..., 0]
    prev = np.ascontiguousarray(wide[:, 40:40 + width])
    cur = np.ascontiguousarray(wide[:, 40 - shift:40 - shift + width])
    return prev, cur


def test_registered_as_a_comparison_engine():
    assert "opencv-dis" in bbme.backends()
    backend = get_backend("opencv-dis")
    assert backend.family == "opencv-dis" and backend.exact is False and backend.kind == "cpu"
    assert bbme.variants("opencv-dis") == ["ultrafast"]
    assert resolve("auto")[0].name != "opencv-dis"


@pytest.mark.parametrize("shift", [3, -5, 0, 9])
def test_a_known_horizontal_shift_gives_that_motion(shift):
    prev, cur = _shifted_pair(shift)
    motion, cost = bbme.block_match(prev, cur, block_size=8, search_range=16, backend="opencv-dis")
    # Every block a block or more away from content entering at the edges has that motion, with
    # the sign of the reference (positive: content moved right) ...
    block_x = np.arange(motion.shape[1]) * 8
    inside = (block_x - abs(shift) - 8 >= 0) & (block_x + abs(shift) + 16 <= prev.shape[1])
    assert (motion[:, inside] == shift).all()
    ref_motion, _ = reference.block_match(prev, cur, 8, 16)
    assert (ref_motion[:, inside] == shift).all()
    # ... and each cost is the reference's SAD at the motion chosen.
    assert (cost[:, inside] == 0).all()


def test_flow_to_motion_rounds_the_block_mean_and_clips_to_inside_candidates():
    flow = np.zeros((16, 32), np.float32)  # 2 x 4 blocks of 8
    flow[:8, 8:16] = -2.5                  # mean -2.5: motion +2.5, rounds away from zero to 3
    flow[:8, 16:24] = 1.49                 # motion -1.49 -> -1
    flow[8:, 8:16] = 30.0                  # motion -30, clipped to -R = -4
    flow[:8, :8] = -3.0                    # block 0 moving right by 3: its candidate would leave the frame
    flow[8:, 24:] = 2.0                    # last block moving left by 2: likewise
    motion = flow_to_motion(flow, 8, 4, 2, 4, 32)
    assert motion.tolist() == [[0, 3, -1, 0], [0, -4, 0, 0]]
    flow[:8, 8:16] = np.tile([-2.0, -3.0], 32).reshape(8, 8)  # a mean over the block, not one pixel
    assert flow_to_motion(flow, 8, 4, 2, 4, 32)[0, 1] == 3


def test_stream_runs_the_detector_and_rejects_tiny_frames():
    det = bbme.Detector(backend="opencv-dis", maps=True, scale=2)
    clip = SyntheticClip(3, height=120, width=160)
    results = [det.process(frame) for frame in clip]
    assert results[0] is None and results[2].motion.shape == (7, 10)
    assert results[2].threshold == 1  # the pan: 2 px at full size, 1 px processed
    geometry = Params(block_size=4, search_range=2, scale=1).geometry((12, 64))
    with pytest.raises(ValueError, match="at least 16x16"):
        get_backend("opencv-dis").open_stream(geometry)
