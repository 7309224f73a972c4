"""The opencv-sad comparison backend (the conformance suite checks its results against the reference)."""

from __future__ import annotations

import numpy as np
import pytest

import bbme
from bbme import reference
from bbme.backends import get_backend, resolve
from bbme.backends.fallback import cpu_backend_for
from bbme.backends.sad import _GREY_MATRIX, block_sums, sad_search
from bbme.params import Params

cv2 = pytest.importorskip("cv2")


def test_registered_exact_comparison_never_chosen():
    assert "opencv-sad" in bbme.backends()
    backend = get_backend("opencv-sad")
    assert backend.exact is True and backend.comparison is True and backend.kind == "cpu"
    assert bbme.variants("opencv-sad") == ["sad"]
    assert resolve("auto")[0].name != "opencv-sad"
    for name in bbme.backends():
        assert "opencv-sad" not in {b.name for b in cpu_backend_for(get_backend(name))}
    assert get_backend("opencv-stereobm").comparison and get_backend("opencv-dis").comparison
    assert not get_backend("numpy").comparison


def test_grey_rounds_as_the_reference_on_its_halves():
    # Every (B, G) pair, with the R values that put the weighted sum exactly on a half, and random others.
    b, g = np.meshgrid(np.arange(256), np.arange(256), indexing="ij")
    wb, wg, wr = reference.GREY_WEIGHTS
    colours = []
    for r in range(256):
        luma = wb * b + wg * g + wr * r
        halves = (luma % (1 << reference.GREY_SHIFT)) == (1 << (reference.GREY_SHIFT - 1))
        colours.append(np.stack([b[halves], g[halves], np.full(halves.sum(), r)], -1))
    colours = np.concatenate(colours + [np.random.default_rng(0).integers(0, 256, (200_000, 3))])
    assert len(colours) > 200_000
    image = colours.astype(np.uint8).reshape(1, -1, 3)
    np.testing.assert_array_equal(cv2.transform(image, _GREY_MATRIX), reference.to_grey(image))


@pytest.mark.parametrize("block_size, width", [(8, None), (5, None), (8, 7), (3, 1)])
def test_block_sums(block_size, width):
    rng = np.random.default_rng(block_size)
    image = rng.integers(0, 256, (4 * block_size, 60), dtype=np.uint8)
    w = block_size if width is None else width
    got = block_sums(image, block_size, 2, 5, width=width)
    bands = image.astype(np.int64).reshape(4, block_size, 60).sum(axis=1)
    expected = np.stack([bands[:, 2 + block_size * t: 2 + block_size * t + w].sum(axis=1) for t in range(5)], 1)
    np.testing.assert_array_equal(got, expected)
    assert got.dtype == np.int32


def test_every_offsets_sads_and_the_winner_match_the_reference():
    rng = np.random.default_rng(4)
    prev = rng.integers(0, 256, (48, 100), dtype=np.uint8)
    cur = np.roll(prev, 3, axis=1)
    sads, order = sad_search(prev, cur, 8, 6)
    assert order.tolist() == reference.motion_order(6)
    for k, m in enumerate(order.tolist()):
        for j in range(100 // 8):
            x = j * 8 - m
            block = cur[:8, j * 8:j * 8 + 8].astype(int)
            if 0 <= x and x + 8 <= 100:
                assert sads[k, 0, j] == np.abs(block - prev[:8, x:x + 8].astype(int)).sum()
            else:
                assert sads[k, 0, j] == np.iinfo(np.int32).max
    motion, cost = reference.block_match(prev, cur, 8, 6)
    best = sads.argmin(axis=0)
    np.testing.assert_array_equal(order[best], motion)
    np.testing.assert_array_equal(sads.min(axis=0), cost)


@pytest.mark.parametrize("search_range, offsets, disparities", [(16, 33, 48), (32, 65, 80)])
def test_rows_say_what_each_engine_computes(search_range, offsets, disparities):
    geometry = Params(block_size=8, search_range=search_range, scale=2).geometry((480, 640, 3))
    sbm = get_backend("opencv-stereobm").open_stream(geometry)
    assert f"numDisparities {disparities}" in sbm.search_work()
    assert f"bbme searches {offsets}" in sbm.search_work() and "dense per-pixel" in sbm.search_work()
    sad = get_backend("opencv-sad").open_stream(geometry)
    assert sad.search_work().startswith(f"block SAD, {offsets} offsets a block")
    assert "optical flow" in get_backend("opencv-dis").open_stream(geometry).search_work()
    assert get_backend("numpy").open_stream(geometry).search_work() == f"block SAD, {offsets} offsets a block"


def test_closed_stream_refuses_work():
    geometry = Params(block_size=4, search_range=2, scale=1).geometry((16, 16))
    stream = get_backend("opencv-sad").open_stream(geometry)
    stream.close()
    with pytest.raises(RuntimeError, match="closed"):
        stream.run(np.zeros((1, 16, 16), np.uint8))
    assert stream.memory() == {"device": 0, "host": 0}
