"""The host stages of the default preset, one by one, on hand-made inputs whose answer is known."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import bbme
from bbme import reference
from bbme.params import Params
from bbme.presets import PRESETS, Preset, resolve_preset
from bbme.result import Obstacle, StepOutputs
from bbme.stages.change import MIN_CHANGE_SPREAD, camera_still, changed_blocks, moving_changed_blocks
from bbme.stages.confidence import confident_blocks, searchable_range
from bbme.stages.frame import HostStages
from bbme.stages.egomotion import fit_background
from bbme.stages.growth import theil_sen
from bbme.stages.hysteresis import SteeringFilter
from bbme.stages.moving import moving_blocks
from bbme.stages.regions import moving_regions
from bbme.stages.tracking import Tracker, box_iou
from bbme.synthetic import SyntheticClip, Walker

GEOMETRY = Params(block_size=8, search_range=6, scale=1).geometry((48, 80))  # 6 x 10 blocks
FIT_GEOMETRY = Params().geometry((480, 640))  # the paper setting: 30 x 40 blocks, R 16


def grid(value, dtype=np.int32):
    return np.full(GEOMETRY.grid_shape, value, dtype=dtype)


# -- confidence ------------------------------------------------------------------------------------

def test_searchable_range_is_cut_at_the_frame_edges():
    lowest, highest = searchable_range(GEOMETRY)
    # Block column 0 (x0 = 0) cannot look left of the frame: motions <= 0 only; the last (x0 = 72) the other way.
    assert (lowest[0], highest[0]) == (-6, 0) and (lowest[-1], highest[-1]) == (0, 6)
    assert (lowest[5], highest[5]) == (-6, 6)


def confidence(motion, cost, second, texture, vertical_texture=0, **options):
    settings = {"uniqueness": 15, "distinctness": 50, "min_texture": 2, **options}
    return confident_blocks(grid(motion), grid(cost), grid(second), grid(texture), grid(vertical_texture),
                            geometry=GEOMETRY, **settings)


def test_each_confidence_test_rejects_its_own_case():
    pairs = 8 * 7
    good = dict(motion=1, cost=100, second=1000, texture=10 * pairs)
    assert confidence(**good)[:, 1:-1].all()
    assert not confidence(**dict(good, texture=2 * pairs - 1)).any(), "textureless"
    assert not confidence(**dict(good, second=114)).any(), "runner-up within 15 % of the winner"
    # Within the ratio but closer than half the texture: a repeating pattern on a clean image.
    assert not confidence(**dict(good, cost=0, second=10 * pairs // 2 - 1)).any()
    assert confidence(**dict(good, cost=0, second=10 * pairs // 2))[:, 1:-1].all()
    # A winner at an end of the searchable range may be the best of a cut-off range.
    at_end = confidence(**dict(good, motion=6))
    assert not at_end.any()
    edge = confidence(**dict(good, motion=0))
    assert not edge[:, 0].any() and not edge[:, -1].any() and edge[:, 1:-1].all()


def test_a_winner_that_a_vertical_slide_could_give_is_not_trusted():
    pairs = 8 * 7
    good = dict(motion=1, cost=100, second=1000, texture=10 * pairs, vertical_distinctness=50)
    # The runner-up is worse by 900: half a row's slide of a block of vertical texture 1800 costs as much.
    assert confidence(**good, vertical_texture=1800)[:, 1:-1].all()
    assert not confidence(**good, vertical_texture=1801).any(), "a block of horizontal edges"
    assert confidence(**dict(good, vertical_distinctness=0), vertical_texture=10**6)[:, 1:-1].all()
    with pytest.raises(ValueError, match="vertical_texture"):
        confident_blocks(grid(1), grid(100), grid(1000), grid(10 * pairs), None, geometry=GEOMETRY,
                         uniqueness=15, distinctness=50, min_texture=2, vertical_distinctness=50)


def test_the_vertical_test_is_left_out_while_the_camera_stands_still():
    g = FIT_GEOMETRY
    motion = np.zeros(g.grid_shape, np.int32)
    cost, second = np.full(g.grid_shape, 100, np.int32), np.full(g.grid_shape, 2000, np.int32)
    texture, vertical = np.full(g.grid_shape, 2000, np.int32), np.full(g.grid_shape, 1000, np.int32)
    vertical[5, 5:10] = 5000  # a floor's joint: horizontal edges, a runner-up within half a row's slide
    stages = HostStages(PRESETS["default"], Params(), g, streams=1, fps=None, path_width=0.3, margin=0.0)

    def valid(motion):
        out = StepOutputs(histogram=np.zeros(g.bins, np.int32), threshold=0,
                          projection=np.zeros(g.grid_width, np.int32),
                          column_top=np.zeros(g.grid_width, np.int32), column_bottom=np.zeros(g.grid_width, np.int32),
                          motion=motion, cost=cost, second=second, texture=texture, vertical_texture=vertical)
        return stages(out, 0).valid

    assert camera_still(motion, texture, geometry=g, min_texture=2)
    assert valid(motion)[5, 5:10].all()       # a still camera's rows do not slide
    panned = motion + 4
    assert not camera_still(panned, texture, geometry=g, min_texture=2)
    moving = valid(panned)
    assert not moving[5, 5:10].any() and moving[10:20, 10:20].all()


def test_no_runner_up_counts_as_unique():
    pairs = 8 * 7
    assert confidence(motion=1, cost=5, second=reference.NO_RUNNER_UP, texture=3 * pairs)[:, 1:-1].all()


# -- ego-motion ------------------------------------------------------------------------------------

def field(gh, gw, p):
    rows, cols = np.mgrid[0:gh, 0:gw]
    x = (cols + 0.5) / gw * 2 - 1
    y = (rows + 0.5) / gh * 2 - 1
    return p[0] + p[1] * x + p[2] * y + p[3] * x * x + p[4] * x * y


@pytest.mark.parametrize("coefficients", [(3, 0, 0, 0, 0), (-2, 0, 0, 1.5, 0), (0, 6, 0, 0, 4), (1, -4, 2, 1, -3)],
                         ids=["pan", "yaw", "forward over a floor", "all"])
def test_fit_recovers_a_background_with_a_walker_in_it(coefficients):
    gh, gw = 30, 40
    motion = np.rint(field(gh, gw, coefficients)).astype(np.int32)
    motion[5:25, 10:16] = 12  # a walker: 120 of 1200 blocks moving otherwise
    confident = np.ones((gh, gw), bool)
    confident[::7, ::3] = False
    model = fit_background(motion, confident, min_blocks=20, spread_floor=0.5)
    truth = field(gh, gw, coefficients)
    background = np.ones((gh, gw), bool)
    background[5:25, 10:16] = False
    assert np.abs(model.field - truth)[background].max() < 0.6  # within the rounding of integer motions
    assert model.spread == 0.5 and model.inliers < model.blocks
    moving = moving_blocks(motion, confident, model, geometry=FIT_GEOMETRY, spreads=3.0, min_residual=1.5)
    assert moving[5:25, 10:16][confident[5:25, 10:16]].all() and not moving[background].any()


@pytest.mark.parametrize("size", [1, 2, 3, 10, 11, 1200, 1201])
def test_the_stages_median_is_numpys(size):
    # The host stages' own median (one sort) is np.median exactly, for odd and even counts and with ties.
    from bbme.stages.robust import median

    values = np.random.default_rng(size).integers(-3, 4, size).astype(np.float64) + 0.25 * (size % 2)
    assert median(values) == np.median(values)
    assert median(values[::-1].copy()) == np.median(values)


@pytest.mark.parametrize("terms", [1, 3, 5])
def test_the_fits_normal_equations_are_the_weighted_least_squares_ones(terms):
    # Each iteration sums fixed per-block products with the weights: the same normal matrix and
    # right-hand side as weighting the design matrix directly.
    from bbme.stages.egomotion import _design

    rng = np.random.default_rng(terms)
    design = _design(30, 40, terms)
    used = np.flatnonzero(rng.random(1200) < 0.7)
    weights = rng.random(used.size)
    a_t = design.terms.take(used, axis=1)
    pairs = design.pairs
    sums = weights @ design.table.take(used, axis=0)
    np.testing.assert_allclose(sums[:pairs][design.where], (a_t * weights) @ a_t.T, rtol=1e-12)
    np.testing.assert_allclose(sums[pairs:], a_t @ weights, rtol=1e-12)
    assert design.where.shape == (terms, terms) and (design.where == design.where.T).all()
    assert design.table.shape == (1200, terms * (terms + 1) // 2 + terms) and pairs == terms * (terms + 1) // 2


def test_fit_needs_enough_blocks_and_fits_fewer_terms_with_few():
    motion = np.full((30, 40), 2, np.int32)
    confident = np.zeros((30, 40), bool)
    confident[0, :19] = True
    assert fit_background(motion, confident, min_blocks=20, spread_floor=0.5) is None
    confident[0, :25] = True
    model = fit_background(motion, confident, min_blocks=20, spread_floor=0.5)
    assert len(model.coefficients) == 1 and model.coefficients[0] == pytest.approx(2)
    assert not moving_blocks(motion, confident, None, geometry=FIT_GEOMETRY, spreads=3, min_residual=1.5).any()


def test_a_followed_walker_moves_against_the_background():
    # The camera follows the walker: the walker is still, the background moves: both directions count.
    motion = np.full((30, 40), -4, np.int32)
    motion[8:22, 18:24] = 0
    confident = np.ones((30, 40), bool)
    model = fit_background(motion, confident, min_blocks=20, spread_floor=0.5)
    moving = moving_blocks(motion, confident, model, geometry=FIT_GEOMETRY, spreads=3, min_residual=1.5)
    assert moving[8:22, 18:24].all() and moving.sum() == 14 * 6


def test_a_balanced_fit_keeps_a_background_that_a_textured_walker_outnumbers():
    # A followed walker in print clothes holds most of the confident blocks, in one corner of the grid;
    # the textureless background leaves a few spread over the rest. Counted block by block, the walker is
    # the "background"; counted cell by cell (balance), the background is.
    motion = np.full((30, 40), 5, np.int32)
    motion[6:24, 16:24] = 0
    confident = np.zeros((30, 40), bool)
    confident[6:24, 16:24] = True  # 144 walker blocks
    confident[::4, ::5] = True  # 80 background blocks over the whole grid (a few on the walker)
    plain = fit_background(motion, confident, min_blocks=20, spread_floor=0.5, max_terms=1)
    balanced = fit_background(motion, confident, min_blocks=20, spread_floor=0.5, max_terms=1, balance=3)
    assert plain.coefficients[0] == pytest.approx(0, abs=0.01)
    assert balanced.coefficients[0] == pytest.approx(5, abs=0.01) and balanced.spread == 0.5
    moving = moving_blocks(motion, confident, balanced, geometry=FIT_GEOMETRY, spreads=3, min_residual=1.5)
    assert moving[6:24, 16:24].all() and moving.sum() == 18 * 8


def test_balance_weights_give_every_occupied_cell_the_same_weight():
    from bbme.stages.egomotion import balance_weights

    used = np.array([0, 1, 2, 39, 1199])  # three blocks in the top-left cell, one top-right, one bottom-right
    weights = balance_weights((30, 40), used, 2)
    np.testing.assert_allclose(weights, np.array([1 / 3, 1 / 3, 1 / 3, 1, 1]) * 5 / 3)
    assert weights.mean() == pytest.approx(1)


def test_the_weighted_median_and_spread():
    from bbme.stages.robust import weighted_median, weighted_spread

    values = np.array([3.0, 1.0, 2.0, 10.0])
    assert weighted_median(values, np.ones(4)) == 2.0  # the lower middle value of an even count
    assert weighted_median(values, np.array([1, 1, 1, 5.0])) == 10.0
    assert weighted_median(values, np.array([1, 4, 1, 1.0])) == 1.0
    assert weighted_spread(np.array([-1.0, 1.0, 4.0]), np.ones(3), 0.5) == pytest.approx(1.4826)
    assert weighted_spread(np.zeros(3), np.ones(3), 0.5) == 0.5


def test_the_weighted_median_of_integers_counts_what_the_sort_orders():
    # The fit's start takes the integer motions' weighted median by a weighted count: the same value.
    from bbme.stages.robust import weighted_median, weighted_median_of_integers

    rng = np.random.default_rng(5)
    for _ in range(300):
        values = rng.integers(-16, 17, int(rng.integers(1, 200)))
        weights = rng.random(values.size) + 0.01
        assert weighted_median_of_integers(values, weights) == weighted_median(values.astype(np.float64), weights)


def test_blocks_whose_range_cuts_off_the_background_are_not_judged():
    # A pan moves the image 5 px left (motion -5). The last block column can search only motions 0..16
    # (its candidates must stay inside the frame), so whatever it finds there says nothing; the first
    # column (motions -16..0) still sees the background and a walker in it.
    geometry = FIT_GEOMETRY
    lowest, highest = searchable_range(geometry)
    assert (lowest[-1], highest[-1]) == (0, 16) and (lowest[0], highest[0]) == (-16, 0)
    motion = np.full(geometry.grid_shape, -5, np.int32)
    motion[:, -1] = 7                # the cut-off column's best guesses
    motion[10:20, 0] = -12           # a walker at the left edge, moving faster than the pan
    confident = np.ones(geometry.grid_shape, bool)
    model = fit_background(motion, confident, min_blocks=20, spread_floor=0.5)
    assert model.field[:, -1].max() < lowest[-1]
    moving = moving_blocks(motion, confident, model, geometry=geometry, spreads=3, min_residual=1.5)
    assert not moving[:, -1].any()
    assert moving[10:20, 0].all() and moving.sum() == 10


def test_vertical_field_is_the_vertical_part_of_the_fitted_camera_motion():
    # Expansion (p1), a yaw's x^2 (p3) and a floor's x*y (p4) move the image vertically by
    # (Gh / Gw) y (p1 + p3 x + p4 y); p0 and p2 not at all.
    gh, gw = 30, 40
    coefficients = (2.0, 3.0, -1.0, 1.5, 2.5)
    model = fit_background(np.rint(field(gh, gw, coefficients)).astype(np.int32), np.ones((gh, gw), bool),
                           min_blocks=20, spread_floor=0.5)
    rows, cols = np.mgrid[0:gh, 0:gw]
    x, y = (cols + 0.5) / gw * 2 - 1, (rows + 0.5) / gh * 2 - 1
    p = model.coefficients
    np.testing.assert_allclose(model.vertical_field(), gh / gw * y * (p[1] + p[3] * x + p[4] * y))
    pan = fit_background(np.full((gh, gw), 4, np.int32), np.ones((gh, gw), bool), min_blocks=20,
                         spread_floor=0.5, max_terms=1)
    assert not pan.vertical_field().any()


def test_blocks_the_camera_moves_vertically_are_not_judged():
    # Driving forward: u = 8 x, so v = (Gh / Gw) 8 y, up to 5.8 px at the top and bottom rows, and
    # under half a pixel only in the two middle rows. A walker in every row is judged only there.
    geometry = FIT_GEOMETRY
    gh, gw = geometry.grid_shape
    motion = np.rint(field(gh, gw, (0, 8, 0, 0, 0))).astype(np.int32)
    motion[:, 20:23] += 6
    confident = np.ones((gh, gw), bool)
    model = fit_background(motion, confident, min_blocks=20, spread_floor=0.5)
    every = moving_blocks(motion, confident, model, geometry=geometry, spreads=3, min_residual=1.5)
    level = moving_blocks(motion, confident, model, geometry=geometry, spreads=3, min_residual=1.5,
                          max_vertical=0.5)
    assert every[:, 20:23].all()
    slid = np.abs(model.vertical_field()) > 0.5
    assert not level[slid].any() and (level == (every & ~slid)).all()
    assert level[gh // 2 - 1:gh // 2 + 1, 20:23].all()


# -- changed blocks ------------------------------------------------------------------------------------

def _still_scene(motion_value=0):
    """30 x 40 blocks found in place (or all moved by ``motion_value``), costs of noise 300 +- 20."""
    rng = np.random.default_rng(5)
    shape = FIT_GEOMETRY.grid_shape
    motion = np.full(shape, motion_value, np.int32)
    cost = (300 + rng.integers(-20, 21, shape)).astype(np.int32)
    texture = np.full(shape, 2000, np.int32)
    return motion, cost, texture


def test_blocks_that_change_while_the_camera_stands_still():
    motion, cost, texture = _still_scene()
    cost[10:14, 5] = 900              # a walker's blocks, changing in place
    cost[3, 30] = 2500                # costs more than its own texture: rows slid vertically
    cost[20, 20], texture[20, 20] = 900, 50   # no texture to judge by
    motion[25, 10], cost[25, 10] = 1, 900     # found a pixel away: still a candidate
    motion[25, 12], cost[25, 12] = 2, 900     # two pixels: the search saw it move (step 12's business)
    changed = changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=6, min_texture=2)
    assert changed[10:14, 5].all() and changed[25, 10] and changed.sum() == 5
    # A looser test takes the noise itself for change; a stricter one leaves the walker.
    assert changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=0.5, min_texture=2).sum() > 100
    assert not changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=60, min_texture=2).any()


def test_no_block_changes_unless_the_camera_stands_still():
    motion, cost, texture = _still_scene(motion_value=-4)   # a pan: every block moved
    cost[10:14, 5] = 900
    assert not changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=6, min_texture=2).any()
    # Half the textured blocks in place is not a still camera; one more than half is.
    motion, cost, texture = _still_scene()
    cost[10:14, 5] = 900
    half = motion.size // 2
    motion.ravel()[-half:] = 3
    assert not changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=6, min_texture=2).any()
    motion.ravel()[-half] = 0
    assert changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=6, min_texture=2)[10:14, 5].all()
    # Only textured blocks say where the background went: a flat block's winner is arbitrary.
    motion.ravel()[-half:] = 3
    texture.ravel()[-half:] = 10
    assert changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=6, min_texture=2)[10:14, 5].all()
    # Too few textured blocks to say what a still block costs.
    motion, cost, texture = _still_scene()
    texture[:] = 10
    texture[0, :19] = 2000
    cost[0, 0] = 900
    assert not changed_blocks(motion, cost, texture, geometry=FIT_GEOMETRY, spreads=6, min_texture=2).any()


def test_a_walker_growing_in_place_before_a_still_camera_is_found_by_its_change():
    # Straight at the camera: no sideways motion at all, only growth. Without step 12b nothing is found.
    clip = SyntheticClip(20, pan=0, walkers=(Walker(x=320, y=260, width=90, height=240, speed=0, growth=0.02),),
                         seed=3)
    found = {}
    for preset in ("default", "default:change_spreads=none"):
        detector = bbme.Detector(backend="numpy", preset=preset)
        results = [detector.process(clip[i]) for i in range(len(clip))]
        found[preset] = sum(bool(r is not None and r.obstacles
                                 and box_iou(r.obstacles[0], Obstacle(*clip.boxes(i)[0])) > 0.3)
                            for i, r in enumerate(results))
    assert found["default:change_spreads=none"] == 0 and found["default"] >= 15


def _panning_scene():
    """30 x 40 confident blocks of a pan (motion -5) whose costs are a 0.25 +- 0.03 share of their textures."""
    rng = np.random.default_rng(7)
    shape = FIT_GEOMETRY.grid_shape
    motion = np.full(shape, -5, np.int32)
    texture = rng.integers(500, 4000, shape).astype(np.int32)
    vertical_texture = rng.integers(500, 4000, shape).astype(np.int32)
    share = 0.25 + rng.uniform(-0.03, 0.03, shape)
    cost = np.rint(share * (texture + vertical_texture)).astype(np.int32)
    confident = np.ones(shape, bool)
    model = fit_background(motion, confident, min_blocks=20, spread_floor=0.5)
    return motion, cost, texture, vertical_texture, confident, model


def _moving_changed(motion, cost, texture, vertical_texture, confident, model, spreads=6.0, max_vertical=0.5):
    return moving_changed_blocks(motion, cost, texture, vertical_texture, confident, model, geometry=FIT_GEOMETRY,
                                 spreads=spreads, max_vertical=max_vertical)


def _changed_cost(texture, vertical_texture, where):
    return (0.8 * (texture[where] + vertical_texture[where])).astype(np.int32)


def test_blocks_that_change_while_the_camera_moves_stand_out_by_their_cost_per_unit_of_texture():
    motion, cost, texture, vertical_texture, confident, model = _panning_scene()
    walker = (slice(10, 14), slice(5, 7))
    cost[walker] = _changed_cost(texture, vertical_texture, walker)
    # A heavily textured block of the background costs much, but no more per unit of texture than the rest.
    texture[20, 20] = vertical_texture[20, 20] = 20000
    cost[20, 20] = 10000
    motion[25, 10] = -4                        # a pixel from the background: still a candidate
    cost[25, 10] = _changed_cost(texture, vertical_texture, (25, 10))
    motion[25, 12] = -7                        # two pixels: moving, step 12's business
    cost[25, 12] = _changed_cost(texture, vertical_texture, (25, 12))
    confident[5, 30] = False                   # a match not to be trusted: its cost says nothing
    cost[5, 30] = _changed_cost(texture, vertical_texture, (5, 30))
    changed = _moving_changed(motion, cost, texture, vertical_texture, confident, model)
    assert changed[walker].all() and changed[25, 10] and changed.sum() == 9
    assert not _moving_changed(motion, cost, texture, vertical_texture, confident, model, spreads=60).any()
    # Judged by cost alone the textured background block would stand out instead.
    assert cost[20, 20] > cost[walker].max()


def test_changed_blocks_on_a_moving_camera_are_judged_where_step_12_judges():
    motion, cost, texture, vertical_texture, confident, model = _panning_scene()
    cost[:, -1] = 3 * (texture[:, -1] + vertical_texture[:, -1])    # the column the pan cuts off
    assert not _moving_changed(motion, cost, texture, vertical_texture, confident, model)[:, -1].any()
    # Driving forward, the top and bottom rows slide vertically by more than half a pixel: not judged there.
    gh, gw = FIT_GEOMETRY.grid_shape
    motion = np.rint(field(gh, gw, (0, 8, 0, 0, 0))).astype(np.int32)
    model = fit_background(motion, confident, min_blocks=20, spread_floor=0.5)
    cost = (0.25 * (texture + vertical_texture)).astype(np.int32)
    cost[:, 20] = _changed_cost(texture, vertical_texture, (slice(None), 20))
    slid = np.abs(model.vertical_field()) > 0.5
    changed = _moving_changed(motion, cost, texture, vertical_texture, confident, model)
    assert changed[~slid[:, 20], 20].all() and not changed[slid].any()
    assert _moving_changed(motion, cost, texture, vertical_texture, confident, model, max_vertical=None)[:, 20].all()


def test_no_block_changes_on_a_moving_camera_without_a_model_or_enough_candidates():
    motion, cost, texture, vertical_texture, confident, model = _panning_scene()
    cost[10:14, 5] = _changed_cost(texture, vertical_texture, (slice(10, 14), 5))
    assert not _moving_changed(motion, cost, texture, vertical_texture, confident, None).any()
    few = np.zeros_like(confident)
    few[0, 1:20] = True
    few[10:14, 5] = True                         # 23 confident blocks, 4 of them changed: too few to judge by
    assert _moving_changed(motion, cost, texture, vertical_texture, few, model)[10:14, 5].all()
    few[0, 16:20] = False                        # 19
    assert not _moving_changed(motion, cost, texture, vertical_texture, few, model).any()
    # A background of identical shares has no spread: the floor keeps its rounding from counting.
    motion, cost, texture, vertical_texture, confident, model = _panning_scene()
    texture[:], vertical_texture[:], cost[:] = 1000, 1000, 500
    limit = 2000 * (0.25 + 6 * MIN_CHANGE_SPREAD)     # the cost of the score median + 6 floors
    cost[3, 3], cost[4, 4] = limit - 1, limit + 1
    changed = _moving_changed(motion, cost, texture, vertical_texture, confident, model)
    assert changed[4, 4] and changed.sum() == 1


def test_changed_blocks_on_a_moving_camera_join_the_moving_ones_in_the_preset_that_asks():
    motion, cost, texture, vertical_texture, _, _ = _panning_scene()
    walker = (slice(10, 14), slice(5, 8))
    cost[walker] = _changed_cost(texture, vertical_texture, walker)
    out = StepOutputs(histogram=np.zeros(17, np.int32), threshold=0, projection=np.zeros(40, np.int32),
                      column_top=np.zeros(40, np.int32), column_bottom=np.zeros(40, np.int32), motion=motion,
                      cost=cost, second=np.full(motion.shape, 2 ** 31 - 1, np.int32), texture=texture,
                      vertical_texture=vertical_texture)
    masks = {}
    for preset in ("default", "default:moving_change_spreads=none"):
        stages = HostStages(resolve_preset(preset), Params(), FIT_GEOMETRY, streams=1, fps=None,
                            path_width=0.3, margin=0.0)
        masks[preset] = stages(out, 0).mask
    assert masks["default"][walker].all()
    assert not masks["default:moving_change_spreads=none"].any()


# -- regions -----------------------------------------------------------------------------------------

def test_regions_bridge_small_gaps_and_need_enough_blocks():
    mask = np.zeros((10, 12), bool)
    mask[2:6, 1] = True
    mask[2:6, 3] = True       # two blocks away from column 1: one region with bridge 1
    mask[8, 10] = True        # a speck
    regions = moving_regions(mask, block_size=8, scale=2, min_blocks=6, bridge=1)
    assert regions == [Obstacle(x0=16, y0=32, x1=64, y1=96, blocks=8)]
    assert moving_regions(mask, block_size=8, scale=2, min_blocks=6, bridge=0) == []
    assert len(moving_regions(mask, block_size=8, scale=2, min_blocks=1, bridge=0)) == 3
    assert moving_regions(np.zeros((4, 4), bool), block_size=8, scale=1, min_blocks=1) == []


# -- tracking ----------------------------------------------------------------------------------------

def box(x0, width=40, y0=10, height=100, blocks=10):
    return Obstacle(x0=int(x0), y0=y0, x1=int(x0 + width), y1=y0 + height, blocks=blocks)


def make_tracker(**options):
    settings = dict(cell=16, confirm_hits=3, confirm_window=5, max_misses=2, min_iou=0.1, fps=20.0)
    return Tracker(**{**settings, **options})


def test_a_track_is_confirmed_after_three_of_five_and_kept_through_a_short_gap():
    tracker = make_tracker()
    seen = [tracker.update([box(100 + 4 * t)]) for t in range(3)]
    assert [t[0].confirmed for t in seen] == [False, False, True]
    assert len({t[0].track_id for t in seen}) == 1
    gap = [tracker.update([]) for _ in range(2)]
    assert all(t and t[0].confirmed and t[0].misses == i + 1 for i, t in enumerate(gap))
    assert gap[1][0].box.x0 > seen[-1][0].box.x0, "kept moving with its velocity"
    assert tracker.update([]) == [], "dropped after max_misses"


def test_a_stray_detection_never_confirms():
    tracker = make_tracker()
    assert tracker.update([box(50)])[0].confirmed is False
    # Unconfirmed, it lives while 3 hits in 5 frames are still possible: 2 misses, not 3.
    assert tracker.update([]) and tracker.update([]) and tracker.update([]) == []


def test_velocity_expansion_time_to_contact_and_motion_labels():
    tracker = make_tracker(max_misses=5)
    for t in range(20):  # centre fixed, width growing 5 % a frame: approaching, about 20 frames to contact
        width = 40 * 1.05 ** t
        tracks = tracker.update([box(300 - width / 2, width=width)])
    approaching = tracks[0]
    assert approaching.motion == "approaching" and approaching.expansion > 0.03
    assert 10 < approaching.ttc_frames < 40 and approaching.ttc_s == pytest.approx(approaching.ttc_frames / 20)
    crossing = make_tracker()
    for t in range(10):
        tracks = crossing.update([box(100 + 8 * t)])
    assert tracks[0].motion == "crossing" and tracks[0].velocity == pytest.approx(8, abs=1.5)
    assert tracks[0].ttc_frames is None
    receding = make_tracker()
    for t in range(15):
        tracks = receding.update([box(300, width=80 * 0.96 ** t)])
    assert tracks[0].motion == "receding" and tracks[0].ttc_frames is None


def test_a_box_cut_by_the_frame_edge_is_not_taken_as_approaching():
    # A walker 80 px wide walks in from the left edge at 4 px a frame: while the frame cuts its box
    # (frames 0-17), the box grows without the walker coming nearer; once whole, it is crossing.
    entering, ignorant = make_tracker(extent=640), make_tracker()
    for t in range(30):
        right = 8 + 4 * t
        detection = [Obstacle(x0=0, y0=10, x1=right, y1=110)] if right <= 80 else [box(right - 80, width=80)]
        cut, uncut = entering.update(detection), ignorant.update(detection)
        if t == 12:
            assert uncut[0].motion == "approaching" and uncut[0].ttc_frames is not None, "what the edge rule prevents"
        assert cut[0].ttc_frames is None and cut[0].motion in ("", "crossing")
    assert cut[0].motion == "crossing" and abs(cut[0].expansion) < 0.002 and cut[0].velocity > 2


@pytest.mark.parametrize("n", [2, 3, 4, 5, 7, 10])
def test_theil_sen_is_scipys(n):
    from scipy.stats import theilslopes
    rng = np.random.default_rng(n)
    for _ in range(20):
        x = np.sort(rng.choice(30, n, replace=False)).astype(np.float64)
        y = 16.0 * np.round(rng.normal(8, 1, n)) + x * rng.normal(0, 4)  # block-sized widths, some growth
        ours, theirs = theil_sen(x, y), theilslopes(y, x, alpha=0.90)  # two-sided 90 %: one-sided 95 % below
        assert ours.slope == pytest.approx(theirs.slope, abs=1e-12)
        assert ours.level == pytest.approx(theirs.intercept + theirs.slope * x[-1], abs=1e-9)
        if ours.lower is not None:
            assert ours.lower == pytest.approx(theirs.low_slope, abs=1e-12)
        if ours.upper is not None:
            assert ours.upper == pytest.approx(theirs.high_slope, abs=1e-12)
        assert (ours.lower is None) == (ours.upper is None) == (n < 4)
    # Too few points for any rank to reach 95 %: no bound, where scipy clips to the extreme slopes.
    line = theil_sen(np.arange(3.0), np.array([1.0, 2.0, 3.0]))
    assert line.lower is None and line.upper is None


def test_a_forming_region_or_a_jumping_box_gives_no_time_to_contact():
    # A walker at a steady distance: the region fills in while the track is confirmed (64 -> 128 px),
    # then its box jumps by a block now and then, as blocks gain and lose confidence.
    forming = make_tracker(max_misses=5)
    widths = [64, 96, 128, 128, 144, 128, 128, 144, 128, 112, 128, 128, 144, 128]
    for width in widths:
        tracks = forming.update([box(300 - width / 2, width=width)])
        assert tracks[0].ttc_frames is None
    # The same walker coming nearer, its width growing by a block every other frame: a time to contact.
    nearing = make_tracker(max_misses=5)
    for t in range(14):
        width = 128 + 16 * (t // 2)
        tracks = nearing.update([box(300 - width / 2, width=width)])
    assert tracks[0].motion == "approaching" and 10 < tracks[0].ttc_frames < 40


def test_time_to_contact_of_an_object_closing_at_constant_speed():
    # Width k / (T - t): contact at frame T. The inverse width is a line, so the likeliest time to
    # contact (1 / expansion) holds however fast the box grows; the reported one is the latest
    # that the evidence allows, never earlier than the likeliest.
    tracker = make_tracker(max_misses=5, fps=30.0)
    contact = 60
    for t in range(40):
        width = 40 * contact / (contact - t)
        tracks = tracker.update([box(320 - width / 2, width=width)])
    track = tracks[0]
    assert 1 / track.expansion == pytest.approx(contact - 39, rel=0.03)  # boxes of whole pixels
    assert contact - 39 <= track.ttc_frames < 1.2 * (contact - 39)
    assert track.ttc_s == pytest.approx(track.ttc_frames / 30)


def test_tracks_are_snapshots_and_one_to_one():
    tracker = make_tracker()
    first = tracker.update([box(0), box(200)])
    second = tracker.update([box(4), box(204)])
    assert first[0].age == 0 and second[0].age == 1, "an earlier frame's tracks do not change"
    assert {t.track_id for t in second} == {1, 2}
    assert box_iou(box(0), box(20)) == pytest.approx(20 * 100 / (60 * 100))


# -- hysteresis --------------------------------------------------------------------------------------

def test_a_decision_changes_only_once_it_has_held():
    steering = SteeringFilter(hold=3, path_width=0.3, margin=0.0, stop_ttc_s=1.0, stop_ttc_frames=15)
    ahead = [Obstacle(250, 0, 400, 100)]  # steer(): left
    decisions = [steering.update(obs, [], 640).decision.value
                 for obs in [[], ahead, [], ahead, ahead, ahead, []]]
    assert decisions == ["straight", "straight", "straight", "straight", "straight", "left", "left"]


def test_an_imminent_obstacle_stops_at_once():
    steering = SteeringFilter(hold=10, path_width=0.3, margin=0.0, stop_ttc_s=1.0, stop_ttc_frames=15)
    tracker = make_tracker(fps=20.0, max_misses=5)
    for t in range(12):
        width = 60 * 1.2 ** t  # doubling in under 4 frames: contact in about 5 frames, 0.3 s at 20 fps
        tracks = tracker.update([box(320 - width / 2, width=width)])
    ahead = [t.box for t in tracks if t.confirmed]
    assert steering.update(ahead, tracks, 640).decision.value == "stop"
    assert steering.imminent(tracks, 640)


# -- presets -------------------------------------------------------------------------------------------

def test_presets_validate_and_resolve():
    assert resolve_preset("paper") is PRESETS["paper"] and resolve_preset(PRESETS["default"]) is PRESETS["default"]
    with pytest.raises(ValueError, match="preset must be one of"):
        resolve_preset("fastest")
    with pytest.raises(TypeError, match="preset"):
        resolve_preset(3)
    with pytest.raises(ValueError, match="needs confidence"):
        Preset("x", "", background="fit")
    with pytest.raises(ValueError, match="baseline_s"):
        replace(PRESETS["default"], baseline_s=0)
    with pytest.raises(ValueError, match="confirm_hits must be <= confirm_window"):
        replace(PRESETS["default"], confirm_hits=6)
    with pytest.raises(ValueError, match="fit_terms"):
        replace(PRESETS["default"], fit_terms=4)
    for bad in (-0.5, float("nan"), True, "0.5"):
        with pytest.raises(ValueError, match="max_vertical must be None or a finite number >= 0"):
            replace(PRESETS["default"], max_vertical=bad)
    assert replace(PRESETS["default"], max_vertical=None).max_vertical is None
    for setting in ("change_spreads", "moving_change_spreads"):
        for bad in (-1, float("inf"), float("nan"), False, True, "6"):
            with pytest.raises(ValueError, match=f"^{setting} must be None or a finite number >= 0"):
                replace(PRESETS["default"], **{setting: bad})
        with pytest.raises(ValueError, match=f"^{setting} needs background='fit'"):
            replace(PRESETS["paper"], confidence=True, **{setting: 6.0})
        assert getattr(PRESETS["paper"], setting) is None and getattr(PRESETS["default"], setting) == 6.0
    for bad, error, message in ((-1, ValueError, "vertical_range must be >= 0, got -1"),
                                (65, ValueError, "vertical_range must be <= 64, got 65"),
                                (1.0, TypeError, "vertical_range must be an integer, got float 1.0"),
                                (True, TypeError, "vertical_range must be an integer, got bool True")):
        with pytest.raises(error, match=message):
            replace(PRESETS["default"], vertical_range=bad)
        with pytest.raises(error, match=message):
            Params().geometry((48, 64), vertical_range=bad)
    assert PRESETS["paper"].vertical_range == 0 and PRESETS["default"].vertical_range == 3
    assert Params().geometry((480, 640, 3)).vertical_range == 0
    geometry = Params().geometry((480, 640, 3), vertical_range=3)
    assert (geometry.vertical_range, geometry.shifts, geometry.searched_rows) == (3, 7, 240)
    assert bbme.Detector(backend="numpy", preset="default:vertical_range=0").preset.vertical_range == 0
    assert PRESETS["default"].frame_gap(30) == 3 and PRESETS["default"].frame_gap(25) == 3
    assert PRESETS["default"].frame_gap(10) == 1 and PRESETS["default"].frame_gap(None) == 1
    assert PRESETS["paper"].frame_gap(30) == 1


def test_a_preset_named_with_settings_changed():
    tuned = resolve_preset("default:max_vertical=0.25, hold=8,tracking=true,spreads=3")
    assert tuned == replace(PRESETS["default"], name="default:max_vertical=0.25, hold=8,tracking=true,spreads=3",
                            description="default with max_vertical=0.25, hold=8,tracking=true,spreads=3",
                            max_vertical=0.25, hold=8, spreads=3.0)
    assert isinstance(tuned.spreads, float) and resolve_preset("default:max_vertical=none").max_vertical is None
    assert resolve_preset("paper:min_region_blocks=4").background == "peak"
    for text, error, message in (
            ("fastest:hold=2", ValueError, "preset must be one of"),
            ("default:", ValueError, "each setting must be FIELD=VALUE, got ''"),
            ("default:hold", ValueError, "each setting must be FIELD=VALUE"),
            ("default:holds=2", ValueError, "'holds' is not a preset setting"),
            ("default:description=x", ValueError, "'description' is not a preset setting"),
            ("default:hold=2,hold=3", ValueError, "'hold' is set twice"),
            ("default:hold=0", ValueError, "preset 'default:hold=0': hold must be"),
            ("default:hold=2.5", TypeError, "hold must be an integer"),
            ("default:fit_terms=4", ValueError, "fit_terms must be one of"),
            ("default:name=x", ValueError, "'name' is not a preset setting"),
            ("default:spreads=-1", ValueError, "spreads must be a finite number >= 0"),
            ("default:obstacles=blobs", ValueError, "obstacles must be one of"),
            ("default:max_vertical=high", ValueError, "max_vertical must be None or a finite number")):
        with pytest.raises(error, match=message):
            resolve_preset(text)


def test_a_detector_takes_a_preset_named_with_settings():
    clip = list(SyntheticClip(4, height=96, width=128, seed=2))
    named = bbme.Detector(backend="numpy", scale=1, search_range=8, preset="default:hold=1,min_region_blocks=3")
    given = bbme.Detector(backend="numpy", scale=1, search_range=8,
                          preset=replace(PRESETS["default"], hold=1, min_region_blocks=3))
    assert named.preset.hold == 1 and named.preset.min_region_blocks == 3
    for frame in clip:
        a, b = named.process(frame), given.process(frame)
        assert (a is None) == (b is None)
        if a is not None:
            assert a.obstacles == b.obstacles and np.array_equal(a.mask, b.mask)


# -- the time baseline ------------------------------------------------------------------------------

def test_each_frame_is_compared_with_the_frame_gap_before_it():
    clip = list(SyntheticClip(8, height=96, width=128, seed=4))
    detector = bbme.Detector(backend="numpy", scale=1, search_range=8, fps=30.0)
    assert detector.frame_gap == 3
    results = [detector.process(f) for f in clip]
    assert results[0] is None
    geometry = detector.geometry
    for t, result in enumerate(results[1:], start=1):
        earlier = max(0, t - 3)
        assert result.frame_gap == t - earlier
        expected = reference.process_pair(clip[earlier], clip[t], geometry)
        assert np.array_equal(result.motion, expected["motion"]) and np.array_equal(result.cost, expected["cost"])
