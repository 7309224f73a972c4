"""Hand-computed golden cases that pin the reference itself (the specification)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bbme import reference
from bbme.params import Params
from bbme.result import Obstacle


def test_grey_weights_sum_to_one():
    assert sum(reference.GREY_WEIGHTS) == 1 << reference.GREY_SHIFT


@pytest.mark.parametrize("bgr, grey", [
    ((0, 0, 0), 0), ((255, 255, 255), 255),
    ((255, 0, 0), 29),    # (1868*255 + 8192) >> 14 = 484532 >> 14
    ((0, 255, 0), 150),   # (9617*255 + 8192) >> 14 = 2460527 >> 14
    ((0, 0, 255), 76),    # (4899*255 + 8192) >> 14 = 1257437 >> 14
    ((10, 20, 30), 22),   # (18680 + 192340 + 146970 + 8192) >> 14 = 366182 >> 14
])
def test_grey_golden(bgr, grey):
    frame = np.array([[bgr]], np.uint8)
    assert reference.to_grey(frame)[0, 0] == grey


def test_grey_within_one_of_opencv():
    frame = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    diff = reference.to_grey(frame).astype(int) - cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY).astype(int)
    assert np.abs(diff).max() <= 1


def test_grey_frame_passes_through():
    frame = np.arange(12, dtype=np.uint8).reshape(3, 4)
    out = reference.to_grey(frame)
    assert np.array_equal(out, frame) and out is not frame


def test_downscale_rounds_half_up_and_crops():
    grey = np.array([
        [1, 2, 0, 0, 9],
        [3, 4, 0, 1, 9],
        [0, 0, 5, 5, 9],
    ], np.uint8)
    # cells: (1+2+3+4+2)//4 = 3; (0+0+0+1+2)//4 = 0 (0.25 rounds down); the last column and row are cropped.
    assert reference.downscale(grey, 2).tolist() == [[3, 0]]
    half = np.array([[0, 0], [1, 1]], np.uint8)  # mean 0.5 rounds up
    assert reference.downscale(half, 2).tolist() == [[1]]
    assert reference.downscale(np.array([[255] * 3] * 3, np.uint8), 3).tolist() == [[255]]


def test_motion_order_and_rank():
    assert reference.motion_order(2) == [0, -1, 1, -2, 2]
    assert [reference.motion_rank(m) for m in reference.motion_order(3)] == list(range(7))
    assert reference.motion_order(0) == [0]


def test_block_match_golden_shift():
    # One row of 4-pixel blocks; the current frame is the previous one moved right by 2.
    prev = np.array([[0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110]], np.uint8).repeat(4, axis=0)
    cur = np.array([[0, 0, 0, 10, 20, 30, 40, 50, 60, 70, 80, 90]], np.uint8).repeat(4, axis=0)
    motion, cost = reference.block_match(prev, cur, 4, 3)
    # Block 0 (0,0,0,10): d=0 gives |0-0|+|0-10|+|0-20|+|10-30| = 50 per row; no valid d<0;
    #   d=+1: (10,20,30,40) -> 10+20+30+30 = 90; so motion 0, cost 4 rows * 50 = 200.
    # Blocks 1 and 2 match exactly at d=-2: motion +2, cost 0.
    assert motion.tolist() == [[0, 2, 2]]
    assert cost.tolist() == [[200, 0, 0]]
    assert motion.dtype == np.int32 and cost.dtype == np.int32


def test_block_match_tie_prefers_negative():
    # Period-2 stripes moved by one pixel: d=+1 and d=-1 both give SAD 0.
    prev = np.array([[0, 9] * 4] * 2, np.uint8)
    cur = np.array([[9, 0] * 4] * 2, np.uint8)
    motion, cost = reference.block_match(prev, cur, 2, 1)
    # Leftmost block: only d in {0, +1} fit; rightmost: only d in {-1, 0}.
    assert motion.tolist() == [[-1, -1, -1, 1]]
    assert cost.tolist() == [[0, 0, 0, 0]]


def test_block_match_flat_is_zero_motion():
    flat = np.full((16, 16), 77, np.uint8)
    motion, cost = reference.block_match(flat, flat, 4, 5)
    assert not motion.any() and not cost.any()


def test_block_match_candidate_must_fit():
    # Frame only one block wide: only d = 0 fits, whatever R is.
    rng = np.random.default_rng(1)
    prev, cur = rng.integers(0, 256, (2, 8, 8), dtype=np.uint8)
    motion, cost = reference.block_match(prev, cur, 8, 50)
    assert motion.tolist() == [[0]]
    assert cost[0, 0] == np.abs(prev.astype(int) - cur.astype(int)).sum()


def test_reduce_golden():
    motion = np.array([
        [0, 1, -5, 0],
        [1, 1, 4, 0],
        [-1, 0, 5, 3],
    ], np.int32)
    out = reference.reduce(motion, 5)
    # magnitudes: 0 x4, 1 x4, 3, 4, 5 x2 -> peak tie between bins 0 and 1: the lower wins.
    assert out["histogram"].tolist() == [4, 4, 0, 1, 1, 2]
    assert out["threshold"] == 0
    assert out["mask"].tolist() == [[False, True, True, False], [True, True, True, False], [True, False, True, True]]
    assert out["projection"].tolist() == [2, 2, 3, 1]
    assert out["column_top"].tolist() == [1, 0, 0, 2]
    assert out["column_bottom"].tolist() == [3, 2, 3, 3]
    assert out["motion_image"].tolist() == [[0, 51, 255, 0], [51, 51, 204, 0], [51, 0, 255, 153]]
    assert out["histogram"].dtype == np.int32 and out["projection"].dtype == np.int32


def test_reduce_zero_range():
    out = reference.reduce(np.zeros((2, 3), np.int32), 0)
    assert out["histogram"].tolist() == [6]
    assert out["threshold"] == 0 and not out["mask"].any()
    assert not out["motion_image"].any()
    assert out["column_top"].tolist() == [2, 2, 2] and out["column_bottom"].tolist() == [0, 0, 0]


def test_find_obstacles_golden():
    projection = np.array([0, 3, 4, 0, 1, 3, 3, 3, 0], np.int32)
    top = np.array([9, 2, 1, 9, 5, 0, 4, 4, 9], np.int32)
    bottom = np.array([0, 5, 6, 0, 6, 3, 7, 8, 0], np.int32)
    found = reference.find_obstacles(projection, top, bottom, block_size=8, scale=2, min_column_blocks=3)
    # Runs: columns 1-2 and 5-7 (column 4 has only one block). A block is 16 input pixels.
    assert found == [
        Obstacle(x0=80, y0=0, x1=128, y1=128, blocks=9),    # 3 columns x 8 rows: area 48*128
        Obstacle(x0=16, y0=16, x1=48, y1=96, blocks=7),     # 2 columns x rows 1..5
    ]
    assert found[0].area == 48 * 128 and found[1].width == 32 and found[1].height == 80


def test_find_obstacles_none_and_all():
    zeros = np.zeros(4, np.int32)
    assert reference.find_obstacles(zeros, zeros + 3, zeros, block_size=4, scale=1, min_column_blocks=1) == []
    full = np.full(4, 3, np.int32)
    found = reference.find_obstacles(full, np.zeros(4, np.int32), full, block_size=4, scale=1, min_column_blocks=3)
    assert found == [Obstacle(0, 0, 16, 12, 12)]


def test_process_pair_detects_a_fast_block():
    rng = np.random.default_rng(2)
    prev = rng.integers(0, 256, (64, 96), dtype=np.uint8)
    cur = np.roll(prev, 1, axis=1)  # the whole scene moves 1 px right
    cur[16:48, 32:48] = np.roll(prev, 6, axis=1)[16:48, 32:48]  # one region moves 6 px
    geometry = Params(block_size=8, search_range=8, scale=1).geometry(cur.shape)
    out = reference.process_pair(prev, cur, geometry)
    assert out["threshold"] == 1
    assert out["motion"][2:6, 4:6].tolist() == [[6, 6]] * 4
    assert out["mask"][2:6, 4:6].all()


# -- step 3b: the vertical registration ---------------------------------------------------------

def test_row_sums_and_shift_costs_golden():
    frame = np.arange(6, dtype=np.uint8)[:, None].repeat(4, axis=1) * 10  # rows 0, 10, ..., 50
    sums = reference.row_sums(frame, 6)
    assert sums.dtype == np.int64 and sums.tolist() == [0, 40, 80, 120, 160, 200]
    moved = np.roll(sums, 1)  # the current frame: every row one down
    costs = reference.shift_costs(sums, moved, 1)
    # Top half rows 1..2, bottom half rows 3..4; shifts in the order 0, -1, +1.
    assert costs.shape == (2, 3) and costs.dtype == np.int64
    assert costs.tolist() == [[80, 0, 160], [80, 0, 160]]
    assert reference.vertical_shift(costs) == -1


def test_vertical_shift_needs_both_halves_and_breaks_ties_by_rank():
    assert reference.vertical_shift(np.array([[5, 1, 9], [5, 9, 1]])) == 0  # the halves disagree
    assert reference.vertical_shift(np.array([[5, 9, 1], [7, 9, 1]])) == 1
    assert reference.vertical_shift(np.array([[4, 4, 4], [4, 4, 4]])) == 0  # all equal: the smallest rank
    assert reference.vertical_shift(np.array([[9, 2, 2, 2, 2], [9, 2, 2, 2, 2]])) == -1
    assert reference.vertical_shift(np.zeros((2, 7), np.int64)) == 0


def test_register_rows_repeats_the_edge_and_keeps_the_rest():
    prev = np.arange(10, dtype=np.uint8)[:, None].repeat(3, axis=1)
    down = reference.register_rows(prev, 2, 8)  # rows 8 and 9 are not searched
    assert down[:, 0].tolist() == [2, 3, 4, 5, 6, 7, 7, 7, 8, 9]
    up = reference.register_rows(prev, -3, 8)
    assert up[:, 0].tolist() == [0, 0, 0, 0, 1, 2, 3, 4, 8, 9]
    assert prev[:, 0].tolist() == list(range(10))  # a new array; the input is untouched


def test_registered_previous_undoes_a_nod():
    rng = np.random.default_rng(5)
    scene = rng.integers(0, 256, (60, 40), dtype=np.uint8)
    prev, cur = scene[10:50], scene[8:48]  # the camera tilted up: the content moved 2 rows down
    registered = reference.registered_previous(prev, cur, 8, 3)
    assert np.array_equal(registered[2:40], cur[2:40])
    assert reference.registered_previous(prev, cur, 8, 0) is prev
    motion, cost = reference.block_match(registered, cur, 8, 4)
    assert (motion[1:] == 0).all() and (cost[1:] == 0).all()
