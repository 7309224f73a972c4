"""Warp-specific behaviour: device names, errors, compile caching, variant lists, memory.

Exactness of every variant against the reference is the conformance suite's
job (tests/test_conformance.py); the exactness checks here cover what only
the Warp streams do: uneven row bands of ``split``, the graph variant's
parity across ``reset`` and the search it captures, the tiled and candidates
variants' fallbacks, and the candidates search with the lanes a GPU runs
(Warp's cooperative CPU blocks run them here) and its packed keys.
"""

from __future__ import annotations

import numpy as np
import pytest

import bbme
from bbme import reference
from bbme.backends import BackendUnavailableError, get_backend
from bbme.backends.base import load_object
from bbme.params import Params
from bbme.synthetic import SyntheticClip

wp = pytest.importorskip("warp")

from bbme.backends.warp import WarpBackend  # noqa: E402

CPU = "warp:cpu"
needs_cpu = pytest.mark.skipif(CPU not in bbme.backends(), reason=bbme.unavailable().get(CPU, "warp:cpu unavailable"))


def cuda_names():
    return [n for n in bbme.backends() if n.startswith("warp:cuda:")]


def run_pairs(stream, frames):
    """Run ``frames`` (each (batch, H, W[, 3])) through ``stream``; the outputs of every frame after the first."""
    outputs = [stream.run(f) for f in frames]
    assert outputs[0] is None
    return outputs[1:]


def assert_matches_reference(outputs, frames, geometry):
    """Every output of every stream equals the reference; the runner-up and texture too where they came back."""
    s, r = geometry.block_size, geometry.search_range
    for i, per_stream in enumerate(outputs, start=1):
        for b, out in enumerate(per_stream):
            ref = reference.process_pair(frames[i - 1][b], frames[i][b], geometry)
            if out.second is not None or out.texture is not None:
                prev, cur = (reference.preprocess(frames[k][b], geometry.scale) for k in (i - 1, i))
                ref.update(second=reference.runner_up(prev, cur, ref["motion"], s, r), texture=reference.texture(cur, s))
            for name in ("motion", "cost", "mask", "motion_image", "histogram", "projection",
                         "column_top", "column_bottom") + (("second", "texture") if "second" in ref else ()):
                got, want = getattr(out, name), ref[name]
                assert got.dtype == want.dtype and got.shape == want.shape, name
                assert np.array_equal(got, want), f"{name} differs at frame {i}, stream {b}"
            assert type(out.threshold) is int and out.threshold == ref["threshold"]


# -- names and probing ------------------------------------------------------------------------

def test_probe_lists_gpus_first_then_cpu():
    names, unavailable = WarpBackend.probe()
    cuda = [n for n in names if n.startswith("warp:cuda:")]
    assert names[:len(cuda)] == cuda, "CUDA devices must come before the CPU"
    assert set(names) - set(cuda) <= {CPU}
    if not cuda:
        assert unavailable.get("warp:cuda:N"), "a missing GPU must come with a reason"
    if CPU not in names:
        assert "warp-clang" in unavailable[CPU]
    for name in names:
        assert name in bbme.backends()


@pytest.mark.parametrize("name", ["warp:gpu", "warp:cuda", "warp:cuda:x", "warp:cuda:01", "warp:cpu:0", "warp:", "warp:cuda:-1", "warpcpu"])
def test_malformed_names_raise_value_error(name):
    with pytest.raises(ValueError, match="warp:cuda:N"):
        WarpBackend.open(name)


def test_missing_cuda_device_is_unavailable_with_reason():
    missing = f"warp:cuda:{len(cuda_names()) + 3}"
    with pytest.raises(BackendUnavailableError, match=missing):
        WarpBackend.open(missing)
    if not cuda_names():
        with pytest.raises(BackendUnavailableError) as info:
            WarpBackend.open("warp:cuda:0")
        assert bbme.unavailable()["warp:cuda:N"] in str(info.value)


def test_name_must_be_a_string():
    with pytest.raises(TypeError, match="backend must be a string"):
        WarpBackend.open(0)


@needs_cpu
def test_cpu_backend_describes_the_device():
    backend = get_backend(CPU)
    assert backend.kind == "cpu" and backend.name == CPU
    assert "CPU" in backend.description and wp.__version__ in backend.description
    assert backend.device.is_cpu


def test_cuda_backend_describes_the_gpu():
    if not cuda_names():
        pytest.skip("no CUDA device here")
    backend = get_backend(cuda_names()[0])
    assert backend.kind == "gpu" and backend.device.is_cuda
    assert backend.device.name in backend.description


@needs_cpu
def test_family_name_alone_opens_the_fastest_device():
    assert WarpBackend.open("warp").name == WarpBackend.probe()[0][0]


# -- variants ---------------------------------------------------------------------------------

def fake_backend(kind):
    """A backend of ``kind`` without a device, enough for the variant tables."""
    return WarpBackend(f"warp:{'cuda:0' if kind == 'gpu' else 'cpu'}", kind=kind, description="test", device=None)


def test_variant_lists_per_device_kind():
    cpu, gpu = fake_backend("cpu"), fake_backend("gpu")
    assert "split" in cpu.variants() and "split" not in gpu.variants()
    for variant in ("naive", "tiled", "candidates", "pruned", "graph"):
        assert variant in cpu.variants() and variant in gpu.variants()
    assert cpu.default_variant == "split" and gpu.default_variant == "graph"
    assert set(cpu.variants()) | set(gpu.variants()) == set(WarpBackend.VARIANTS)


def test_cpu_only_variant_rejected_on_gpu():
    with pytest.raises(ValueError, match="runs on the CPU only"):
        fake_backend("gpu").resolve_variant("split")
    with pytest.raises(ValueError, match="variant must be one of"):
        fake_backend("cpu").resolve_variant("fastest")
    with pytest.raises(TypeError, match="variant must be a string"):
        fake_backend("cpu").resolve_variant(3)


@needs_cpu
def test_registry_lists_default_first():
    listed = bbme.variants(CPU)
    assert listed[0] == "split"
    assert sorted(listed) == sorted(get_backend(CPU).variants())


# -- streams ----------------------------------------------------------------------------------

def geometry(shape, **params):
    return Params(**params).geometry(shape)


@needs_cpu
@pytest.mark.parametrize("confidence", [False, True])
@pytest.mark.parametrize("variant", ["naive", "tiled", "candidates", "pruned", "split", "graph"])
def test_no_allocation_or_compilation_per_frame(variant, confidence, monkeypatch):
    import warp._src.context as context

    clip = SyntheticClip(6, height=96, width=128, seed=2)
    frames = [f[None] for f in clip]
    stream = get_backend(CPU).open_stream(geometry(frames[0].shape[1:], block_size=8, search_range=8, scale=2),
                                          variant=variant, confidence=confidence)
    stream.run(frames[0])
    memory = stream.memory()
    events = []
    allocator = wp.get_device("cpu").get_allocator()
    original_allocate = allocator.allocate
    monkeypatch.setattr(allocator, "allocate", lambda size: events.append(("alloc", size)) or original_allocate(size))
    original_exec = context.ModuleExec.__init__

    def counting_exec(self, *args, **kwargs):
        events.append(("module load",))
        original_exec(self, *args, **kwargs)

    monkeypatch.setattr(context.ModuleExec, "__init__", counting_exec)
    for frame in frames[1:]:
        stream.run(frame, maps=True)
        stream.run(frame, maps=False)
    assert events == []
    assert stream.memory() == memory
    stream.close()


@needs_cpu
def test_memory_counts_the_buffers():
    g = geometry((480, 640, 3), block_size=8, search_range=16, scale=2)
    stream = get_backend(CPU).open_stream(g, variant="naive", batch=2)
    grid = g.grid_height * g.grid_width
    frames = 2 * 480 * 640 * 3
    processed = 2 * 2 * g.proc_height * g.proc_width
    at_least = frames + processed + 2 * 4 * grid * 4
    memory = stream.memory()
    assert at_least <= memory["device"] <= at_least + 2 * 4 * 4096
    assert memory["host"] == 0  # on warp:cpu the device is the host: no staging copy
    stream.close()
    assert stream.memory() == {"device": 0, "host": 0}


@needs_cpu
def test_kernels_are_built_once_per_geometry():
    from bbme.kernels import warp_reduce, warp_tiled

    g = geometry((64, 96), block_size=8, search_range=5, scale=1)
    first = get_backend(CPU).open_stream(g, variant="tiled")
    second = get_backend(CPU).open_stream(g, variant="tiled")
    assert first._tiled_kernel is second._tiled_kernel
    assert first._rows_kernel is second._rows_kernel
    # One histogram kernel serves every range up to its power-of-two width.
    assert warp_reduce.reduce_rows_kernel(warp_reduce.histogram_width(6)) is first._rows_kernel
    assert warp_reduce.histogram_width(33) == 64
    assert warp_tiled.match_tiled_kernel(8, *first._layout) is first._tiled_kernel
    first.close()
    second.close()


@needs_cpu
def test_upload_rejects_bad_frames_before_any_launch():
    g = geometry((32, 48, 3), block_size=8, search_range=4, scale=1)
    stream = get_backend(CPU).open_stream(g, variant="pruned", batch=2)
    good = np.zeros((2, 32, 48, 3), np.uint8)
    with pytest.raises(ValueError, match=r"frames must have shape \(2, 32, 48, 3\)"):
        stream.upload(good[:1])
    with pytest.raises(TypeError, match="dtype uint8"):
        stream.upload(good.astype(np.int16))
    with pytest.raises(TypeError, match="numpy.ndarray"):
        stream.upload(good.tolist())
    stream.close()
    with pytest.raises(RuntimeError, match="closed"):
        stream.upload(good)


@needs_cpu
@pytest.mark.parametrize("batch", [0, -1, 1.0, True])
def test_batch_is_validated(batch):
    g = geometry((32, 48), block_size=8, search_range=4, scale=1)
    with pytest.raises((TypeError, ValueError), match="batch"):
        get_backend(CPU).open_stream(g, variant="naive", batch=batch)


@needs_cpu
@pytest.mark.parametrize("confidence", [False, True])
def test_split_uneven_bands(monkeypatch, confidence):
    # Three bands of unequal size: block rows 2 + 2 + 3, processed rows 6 + 6 + 11.
    monkeypatch.setattr("os.cpu_count", lambda: 3)
    rng = np.random.default_rng(8)
    g = geometry((23, 61), block_size=3, search_range=5, scale=1)
    stream = get_backend(CPU).open_stream(g, variant="split", batch=2, confidence=confidence)
    assert stream.workers == 3 and stream.bands == [(0, 2), (2, 4), (4, 7)]
    base = rng.integers(0, 256, (2, 23, 61), dtype=np.uint8)
    frames = [base, np.roll(base, 2, axis=2), rng.integers(0, 256, (2, 23, 61), dtype=np.uint8)]
    assert_matches_reference(run_pairs(stream, frames), frames, g)
    stream.close()


@needs_cpu
@pytest.mark.parametrize("search", ["tiled", "candidates"])
@pytest.mark.parametrize("confidence", [False, True])
def test_graph_parity_survives_reset(search, confidence, monkeypatch):
    from bbme.backends.warp.graph import GraphStream

    monkeypatch.setitem(GraphStream.SEARCH, "cpu", search)
    rng = np.random.default_rng(5)
    g = geometry((40, 72, 3), block_size=4, search_range=6, scale=2)
    stream = get_backend(CPU).open_stream(g, variant="graph", confidence=confidence)
    assert isinstance(stream.search, load_object(WarpBackend.VARIANTS[search]))
    frames = [rng.integers(0, 256, (1, 40, 72, 3), dtype=np.uint8) for _ in range(4)]
    assert_matches_reference(run_pairs(stream, frames[:2]), frames[:2], g)
    # After a reset the first frame lands in the other buffer: the other graph replays next.
    stream.reset()
    assert_matches_reference(run_pairs(stream, frames[1:]), frames[1:], g)
    stream.close()


@needs_cpu
@pytest.mark.parametrize("confidence", [False, True])
def test_tiled_falls_back_with_a_warning_when_tiles_do_not_fit(confidence):
    rng = np.random.default_rng(6)
    g = geometry((128, 400), block_size=128, search_range=100, scale=1)
    with pytest.warns(RuntimeWarning, match="naive search kernel"):
        stream = get_backend(CPU).open_stream(g, variant="tiled", confidence=confidence)
    frames = [rng.integers(0, 256, (1, 128, 400), dtype=np.uint8) for _ in range(2)]
    assert_matches_reference(run_pairs(stream, frames), frames, g)
    stream.close()


@needs_cpu
@pytest.mark.parametrize("confidence", [False, True])
def test_pruning_keeps_exact_ties_on_repeated_texture(confidence):
    # A texture of period 3 repeats every candidate's sum: the bound prunes nothing, ties decide.
    row = np.tile(np.array([10, 200, 90], np.uint8), 30)
    prev = np.tile(row, (12, 1))
    cur = np.roll(prev, 1, axis=1)
    frames = [prev[None], cur[None], prev[None]]
    g = geometry(prev.shape, block_size=3, search_range=7, scale=1)
    stream = get_backend(CPU).open_stream(g, variant="pruned", confidence=confidence)
    outputs = run_pairs(stream, frames)
    assert_matches_reference(outputs, frames, g)
    assert (outputs[0][0].motion[:, 1:-1] == 1).all()
    stream.close()


@needs_cpu
@pytest.mark.parametrize("texture", ["random", "period-3", "flat"])
@pytest.mark.parametrize("confidence", [False, True])
def test_pruned_start_guess_never_changes_the_result(texture, confidence):
    # The pruned search starts from the motion map's previous contents; any contents must do.
    rng = np.random.default_rng(12)
    if texture == "random":
        prev = rng.integers(0, 256, (20, 90), dtype=np.uint8)
    elif texture == "period-3":
        prev = np.tile(np.tile(np.array([10, 200, 90], np.uint8), 30), (20, 1))
    else:
        prev = np.full((20, 90), 40, np.uint8)
    cur = np.roll(prev, 1, axis=1)
    frames = [prev[None], cur[None]]
    g = geometry(prev.shape, block_size=4, search_range=7, scale=1)
    stream = get_backend(CPU).open_stream(g, variant="pruned", confidence=confidence)
    stream.run(frames[0])
    for trial in range(3):
        guesses = rng.integers(-10, 11, (g.grid_height, g.grid_width), dtype=np.int32)
        stream._maps.numpy()[0, 0] = guesses
        stream.upload(frames[1])
        stream.preprocess()
        stream.match()
        stream.reduce()
        outputs = [stream.download(maps=True)]
        assert_matches_reference(outputs, frames, g)
    stream.close()


def test_native_no_driver_notice_is_held_back_and_other_lines_pass(capfd):
    import os

    from bbme.backends.warp import _without_native_line

    with _without_native_line("Warp CUDA warning: Could not find"):
        os.write(2, b"Warp CUDA warning: Could not find or load the NVIDIA CUDA driver.\n")
        os.write(2, b"another native message\n")
    err = capfd.readouterr().err
    assert "Could not find" not in err
    assert "another native message" in err


# -- the candidates search and the search graph captures --------------------------------------

needs_cpu_blocks = pytest.mark.skipif(not hasattr(wp.config, "enable_cpu_blocks"),
                                      reason="this Warp has no cooperative CPU blocks")


@pytest.fixture
def gpu_lanes(monkeypatch):
    """Run tile kernels on warp:cpu with the lanes per thread block a GPU launch has."""
    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)


def test_graph_composes_the_search_it_captures():
    from bbme.backends.warp.graph import GraphStream
    from bbme.backends.warp.stream import WarpStream

    assert set(GraphStream.SEARCH) == {"gpu", "cpu"}
    assert GraphStream.SEARCH["gpu"] == "candidates" and GraphStream.SEARCH["cpu"] == "tiled"
    # No class is built at run time: the graph stream holds a stream of the search variant.
    assert not issubclass(GraphStream, WarpStream)
    # match() is written once, in WarpStream: the variants give only the launches it enqueues.
    assert "match" in vars(WarpStream)
    assert all("match" not in vars(load_object(path)) for name, path in WarpBackend.VARIANTS.items() if name != "graph")


def test_graph_forwards_every_step_its_search_writes_for_itself():
    # A step the search stream overrides and the graph stream does not would run Stream's default on
    # the graph: device frames through the host, no pinned staging, no overlapped submit.
    from bbme.backends.base import Stream
    from bbme.backends.warp.graph import GraphStream
    from bbme.backends.warp.stream import WarpStream

    overridden = {name for name in vars(WarpStream) if name in vars(Stream) and not name.startswith("_")}
    assert {"upload_frames", "input_buffer", "submit", "collect"} <= overridden
    assert overridden - set(vars(GraphStream)) == set()


@needs_cpu
def test_graph_replay_leaves_match_and_reduce_nothing_to_launch(monkeypatch):
    g = geometry((32, 48), block_size=8, search_range=4, scale=1)
    stream = get_backend(CPU).open_stream(g, variant="graph")
    calls = []
    for step in ("preprocess", "match", "reduce", "replay"):
        real = getattr(stream.search, step)
        monkeypatch.setattr(stream.search, step, lambda *a, _step=step, _real=real: calls.append(_step) or _real(*a))
    frames = np.random.default_rng(2).integers(0, 256, (3, 1, 32, 48), dtype=np.uint8)
    stream.run(frames[0])
    assert calls == ["preprocess"]  # the first frame: nothing to match, no graph
    calls.clear()
    stream.run(frames[1])
    stream.run(frames[2])
    assert calls == ["replay", "replay"]
    stream.close()


@needs_cpu
@pytest.mark.parametrize("variant", ["graph", "fastest", None])
def test_graph_rejects_a_search_that_is_not_another_variant(variant, monkeypatch):
    from bbme.backends.warp.graph import GraphStream

    monkeypatch.setitem(GraphStream.SEARCH, "cpu", variant)
    with pytest.raises(ValueError, match="other than 'graph'"):
        get_backend(CPU).open_stream(geometry((32, 48), block_size=8, search_range=4, scale=1), variant="graph")


@needs_cpu
def test_graph_opens_the_search_of_its_device_kind():
    from bbme.backends.warp.graph import GraphStream

    g = geometry((32, 48), block_size=8, search_range=4, scale=1)
    stream = get_backend(CPU).open_stream(g, variant="graph")
    assert isinstance(stream, GraphStream)
    assert isinstance(stream.search, load_object(WarpBackend.VARIANTS[GraphStream.SEARCH["cpu"]]))
    assert stream.variant == "graph" and stream.search.variant == "tiled"
    assert stream.device is stream.search.device and stream.memory() == stream.search.memory()
    stream.close()
    with pytest.raises(RuntimeError, match="closed"):
        stream.upload(np.zeros((1, 32, 48), np.uint8))


LAYOUT_CASES = {
    # name: (S, reach, PW, grid_w, rows, multiprocessors)
    "paper": (8, 16, 320, 40, 30, 132),
    "1080p": (16, 32, 1920, 120, 67, 132),
    "batch": (8, 16, 320, 40, 30 * 64, 132),
    "range-0": (8, 0, 48, 6, 5, 1),
    "block-1": (1, 3, 17, 17, 13, 1),
    "wide-range": (4, 700, 1500, 375, 2, 8),
}


@pytest.mark.parametrize("case", list(LAYOUT_CASES))
@pytest.mark.parametrize("cooperative", [True, False])
@pytest.mark.parametrize("confidence", [False, True])
def test_candidate_layout_covers_every_candidate_within_budget(case, cooperative, confidence):
    from bbme.kernels import warp_candidates as wc

    S, reach, pw, gw, rows, sms = LAYOUT_CASES[case]
    layout = wc.candidate_layout(S, reach, pw, gw, cooperative=cooperative, rows=rows, multiprocessors=sms,
                                 confidence=confidence)
    assert layout.confidence == confidence
    candidates = 2 * reach + 1
    assert layout.per_lane * layout.lanes >= candidates > layout.per_lane * (layout.lanes - 1)
    assert 1 <= layout.chunk <= min(gw, wc.MAX_CHUNK)
    assert layout.strip_width == min(layout.chunk * S + 2 * reach, pw)
    assert wc.shared_bytes(S, layout.chunk, layout.lanes, layout.per_lane, layout.strip_width,
                           layout.key_bytes, confidence) <= wc.SHARED_BUDGET
    assert 2 * reach < 2 ** layout.rank_bits
    if cooperative:
        assert layout.threads % wc.WARP_SIZE == 0 and layout.threads <= wc.MAX_THREADS
        # A lane per task, or one block whose tasks loop over a full thread block.
        assert layout.tasks <= layout.threads or (layout.chunk == 1 and layout.threads == wc.MAX_THREADS)
    else:
        assert layout.threads == 1


def test_candidate_layout_refuses_tiles_beyond_shared_memory():
    from bbme.kernels import warp_candidates as wc

    # The current block alone (128 x 128) and its strip (128 x 400) exceed the budget.
    assert wc.candidate_layout(128, 100, 400, 3, cooperative=True) is None
    assert wc.candidate_layout(128, 100, 400, 3, cooperative=False) is None


def test_key_format_switches_to_int64_exactly_when_int32_overflows():
    from bbme.kernels.warp_candidates import key_format

    for block_size in (1, 8, 16, 64, 90, 91, 128, 2048):
        for reach in (0, 1, 2, 255, 256, 511, 512, 4096):
            bits, wide = key_format(block_size, reach)
            assert 2 * reach < 2 ** bits and (bits == 0 or 2 * reach >= 2 ** (bits - 1))
            largest = (255 * block_size * block_size << bits) | (2 ** bits - 1)
            assert wide == (largest >= 2**31 - 1), (block_size, reach)
    # At S = 90 and ranks of 10 bits the largest key is just below the int32 maximum; at S = 91 above.
    assert key_format(90, 300) == (10, False)
    assert key_format(91, 300) == (10, True)


def search_with_layout(prev, cur, block_size, search_range, layout):
    """Motion and cost maps of the candidates kernel for ``layout`` on warp:cpu, straight from one launch."""
    planes = search_planes(prev, cur, block_size, search_range, layout)
    return planes[0], planes[1]


def search_planes(prev, cur, block_size, search_range, layout):
    """The maps planes the candidates kernel for ``layout`` writes on warp:cpu in one launch
    (motion, cost and, for a confidence layout, the runner-up in plane 4)."""
    from bbme.kernels import warp_candidates

    h, w = prev.shape
    grid_h, grid_w = h // block_size, w // block_size
    kernel = warp_candidates.match_candidates_kernel(block_size, layout)
    wp.load_module(kernel.module, device="cpu", block_dim=layout.threads)
    maps = wp.zeros((1, 6 if layout.confidence else 4, grid_h, grid_w), dtype=wp.int32, device="cpu")
    wp.launch_tiled(kernel, dim=(1, grid_h, -(-grid_w // layout.chunk)),
                    inputs=[wp.array(prev[None], dtype=wp.uint8, device="cpu"),
                            wp.array(cur[None], dtype=wp.uint8, device="cpu"), maps,
                            block_size, min(search_range, w - block_size), w, grid_w],
                    block_dim=layout.threads, device="cpu")
    wp.synchronize_device("cpu")
    return maps.numpy()[0]


def assert_search_matches_reference(prev, cur, block_size, search_range, layout):
    planes = search_planes(prev, cur, block_size, search_range, layout)
    motion, cost = planes[0], planes[1]
    want_motion, want_cost = reference.block_match(prev, cur, block_size, search_range)
    if layout.confidence:
        assert np.array_equal(planes[4], reference.runner_up(prev, cur, want_motion, block_size, search_range))
    assert np.array_equal(cost, want_cost)
    assert np.array_equal(motion, want_motion)
    return motion, cost


@needs_cpu
@pytest.mark.parametrize("confidence", [False, True])
def test_maximal_sad_near_the_int32_key_limit(confidence):
    from bbme.kernels import warp_candidates as wc

    # Every candidate costs 255 * S * S and ties: keys reach ((255 S^2) << 10) | rank, within 2% of 2**31.
    block_size, search_range = 90, 300
    prev = np.zeros((90, 700), np.uint8)
    cur = np.full((90, 700), 255, np.uint8)
    bits, wide = wc.key_format(block_size, search_range)
    assert not wide
    # One lane per thread block and one block each: the strip (90 x 693) is too big for a GPU budget.
    layout = wc.CandidateLayout(chunk=1, lanes=-(-(2 * search_range + 1) // 4), per_lane=4,
                                strip_width=min(block_size + 2 * search_range, 700), threads=1,
                                rank_bits=bits, wide_key=False, confidence=confidence)
    motion, cost = assert_search_matches_reference(prev, cur, block_size, search_range, layout)
    assert (cost == 255 * block_size * block_size).all() and not motion.any()


@needs_cpu
@needs_cpu_blocks
@pytest.mark.parametrize("texture", ["random", "maximal"])
@pytest.mark.parametrize("confidence", [False, True])
def test_int64_keys_give_the_same_search(texture, confidence, gpu_lanes):
    import dataclasses

    from bbme.kernels import warp_candidates as wc

    rng = np.random.default_rng(21)
    block_size, search_range = 16, 32
    if texture == "random":
        prev = rng.integers(0, 256, (32, 160), dtype=np.uint8)
        cur = np.roll(prev, 3, axis=1)
        cur[:, :3] = rng.integers(0, 256, (32, 3), dtype=np.uint8)
    else:
        prev, cur = np.zeros((32, 160), np.uint8), np.full((32, 160), 255, np.uint8)
    narrow = wc.candidate_layout(block_size, search_range, 160, 10, cooperative=True, rows=2, confidence=confidence)
    assert not narrow.wide_key and narrow.threads > 1
    wide = dataclasses.replace(narrow, wide_key=True)
    assert_search_matches_reference(prev, cur, block_size, search_range, wide)
    assert_search_matches_reference(prev, cur, block_size, search_range, narrow)


@needs_cpu
@needs_cpu_blocks
@pytest.mark.parametrize("confidence", [False, True])
def test_tasks_beyond_a_thread_block_loop_over_its_lanes(confidence, gpu_lanes):
    from bbme.kernels import warp_candidates as wc

    rng = np.random.default_rng(22)
    prev = rng.integers(0, 256, (8, 240), dtype=np.uint8)
    cur = np.roll(prev, -5, axis=1)
    block_size, search_range = 4, 100  # 201 candidates: 51 tasks per block, over 32 lanes
    layout = wc.candidate_layout(block_size, search_range, 240, 60, cooperative=True, max_threads=32,
                                 confidence=confidence)
    assert layout.chunk == 1 and layout.threads == 32 and layout.tasks > layout.threads
    motion, _ = assert_search_matches_reference(prev, cur, block_size, search_range, layout)
    assert (motion[:, 2:-2] == -5).all()


CANDIDATE_EDGES = {
    "range-0": dict(shape=(40, 48), block_size=8, search_range=0, scale=1),
    "block-1": dict(shape=(13, 17), block_size=1, search_range=3, scale=1),
    "range-wider-than-frame": dict(shape=(26, 24), block_size=8, search_range=40, scale=1),
    "odd-block-scale-2": dict(shape=(46, 150, 3), block_size=7, search_range=9, scale=2),
    "gpu-chunks": dict(shape=(48, 400), block_size=16, search_range=32, scale=1),
}


@needs_cpu
@needs_cpu_blocks
@pytest.mark.parametrize("case", list(CANDIDATE_EDGES), ids=list(CANDIDATE_EDGES))
@pytest.mark.parametrize("confidence", [False, True])
def test_candidates_with_gpu_lanes_match_the_reference(case, confidence, gpu_lanes):
    params = dict(CANDIDATE_EDGES[case])
    shape = params.pop("shape")
    g = geometry(shape, **params)
    rng = np.random.default_rng(len(case))
    stream = get_backend(CPU).open_stream(g, variant="candidates", batch=2, confidence=confidence)
    assert stream._candidates_layout.threads > 1 and stream._candidates_layout.confidence == confidence
    base = rng.integers(0, 256, (2, *shape), dtype=np.uint8)
    frames = [base, np.roll(base, 2, axis=2), rng.integers(0, 256, (2, *shape), dtype=np.uint8)]
    assert_matches_reference(run_pairs(stream, frames), frames, g)
    stream.close()


@needs_cpu
@needs_cpu_blocks
@pytest.mark.parametrize("confidence", [False, True])
def test_graph_of_the_candidates_search_with_gpu_lanes(confidence, gpu_lanes, monkeypatch):
    from bbme.backends.warp.graph import GraphStream

    # The configuration a GPU runs: the graph replays the candidates search of many lanes.
    monkeypatch.setitem(GraphStream.SEARCH, "cpu", "candidates")
    clip = SyntheticClip(4, height=96, width=160, seed=4)
    frames = [f[None] for f in clip]
    g = geometry(frames[0].shape[1:], block_size=8, search_range=8, scale=1)
    stream = get_backend(CPU).open_stream(g, variant="graph", confidence=confidence)
    assert stream.search._candidates_layout.threads > 1
    assert_matches_reference(run_pairs(stream, frames), frames, g)
    stream.close()


@needs_cpu
@pytest.mark.parametrize("confidence", [False, True])
def test_candidates_fall_back_with_a_warning_when_tiles_do_not_fit(confidence):
    rng = np.random.default_rng(7)
    g = geometry((128, 400), block_size=128, search_range=100, scale=1)
    with pytest.warns(RuntimeWarning, match="'candidates' cannot stage.*naive search kernel"):
        stream = get_backend(CPU).open_stream(g, variant="candidates", confidence=confidence)
    assert stream._candidates_kernel is None
    frames = [rng.integers(0, 256, (1, 128, 400), dtype=np.uint8) for _ in range(2)]
    assert_matches_reference(run_pairs(stream, frames), frames, g)
    stream.close()


@needs_cpu
def test_candidates_kernel_is_built_once_per_layout():
    from bbme.kernels import warp_candidates

    g = geometry((64, 96), block_size=8, search_range=5, scale=1)
    first = get_backend(CPU).open_stream(g, variant="candidates")
    second = get_backend(CPU).open_stream(g, variant="candidates")
    assert first._candidates_kernel is second._candidates_kernel
    assert warp_candidates.match_candidates_kernel(8, first._candidates_layout) is first._candidates_kernel
    first.close()
    second.close()


# -- confidence streams: kernels, planes ------------------------------------------------------

@needs_cpu
@pytest.mark.parametrize("variant", ["naive", "tiled", "candidates", "pruned", "split", "graph"])
def test_confidence_kernels_load_for_confidence_streams_only(variant):
    from bbme.kernels import warp_common, warp_naive, warp_pruned

    g = geometry((40, 96), block_size=8, search_range=6, scale=1)
    paper = get_backend(CPU).open_stream(g, variant=variant)
    confident = get_backend(CPU).open_stream(g, variant=variant, confidence=True)
    if variant == "graph":  # the kernels are those of the search the graph captures
        paper, confident = paper.search, confident.search
    confidence_modules = {warp_common.texture.module, warp_naive.match_naive_confidence.module,
                          warp_pruned.match_pruned_confidence.module}
    paper_modules = {module for module, _ in paper._kernel_modules()}
    confident_modules = {module for module, _ in confident._kernel_modules()}
    assert not paper_modules & confidence_modules
    assert paper._maps.shape[1] == 4 and confident._maps.shape[1] == 7
    if variant == "split":
        # The bands run copies of their own: the confidence stream's have the texture and the runner-up search.
        assert all(k.texture is None for k in paper._band_kernels)
        assert all(k.texture is not None for k in confident._band_kernels)
        assert not {k.module for k in paper._band_kernels} & {k.module for k in confident._band_kernels}
    else:
        assert warp_common.texture.module in confident_modules
    if variant in ("naive", "pruned", "split"):
        assert confident._match_kernel.module in confidence_modules
    for search in ("_tiled_kernel", "_candidates_kernel"):
        if getattr(confident, search, None) is not None:
            # A kernel of its own, compiled with the confidence code.
            assert getattr(confident, search) is not getattr(paper, search)
    grid = g.grid_height * g.grid_width
    assert confident.memory()["device"] - paper.memory()["device"] == 3 * 4 * grid
    paper.close()
    confident.close()


@needs_cpu
def test_texture_kernel_in_bands_covers_every_block_row():
    from bbme.kernels import warp_common

    # Launched over bands of block rows, as the split variant does; rows below the grid are never read.
    rng = np.random.default_rng(31)
    proc = rng.integers(0, 256, (2, 23, 61), dtype=np.uint8)
    block_size = 3
    gh, gw = 23 // block_size, 61 // block_size
    maps = wp.zeros((2, 7, gh, gw), dtype=wp.int32, device="cpu")
    proc_array = wp.array(proc, dtype=wp.uint8, device="cpu")
    for first, end in ((0, 3), (3, 4), (4, gh)):
        wp.launch(warp_common.texture, dim=(2, end - first, 1), inputs=[first, proc_array, maps, block_size, 1],
                  device="cpu")
    wp.synchronize_device("cpu")
    for b in range(2):
        assert np.array_equal(maps.numpy()[b, 5], reference.texture(proc[b], block_size))
        assert np.array_equal(maps.numpy()[b, 6], reference.vertical_texture(proc[b], block_size))
