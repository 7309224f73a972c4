"""The OpenCL family itself: names, errors, program cache, variants, memory, and each variant's
internal paths (row chunks, candidate passes, wide sums, pruning guesses) against the reference.

The cross-backend exactness suite is tests/test_conformance.py; these tests only run where an
OpenCL device is present.
"""

from __future__ import annotations

import sys

import numpy as np
import pytest

import bbme
from bbme import reference
from bbme.backends import BackendUnavailableError, get_backend
from bbme.backends.base import Stream
from bbme.backends.opencl import INSTALL_HINT, OpenCLBackend
from bbme.params import Params
from bbme.synthetic import SyntheticClip

cl = pytest.importorskip("pyopencl")

NAMES, REASONS = OpenCLBackend.probe()
if not NAMES:
    pytest.skip(f"no OpenCL device here: {REASONS}", allow_module_level=True)

from bbme.backends.opencl import stream as stream_module  # noqa: E402  (needs pyopencl)
from bbme.backends.opencl.tiled import TiledStream  # noqa: E402

VARIANTS = ("naive", "tiled", "cpu", "pruned")
CONCRETE = [n for n in NAMES if n != "opencl"]
FIRST = CONCRETE[0]


def reference_pairs(frames, geometry):
    """(motion, cost) of the reference for each consecutive pair of frames."""
    grey = [reference.preprocess(f, geometry.scale) for f in frames]
    return [reference.block_match(p, c, geometry.block_size, geometry.search_range) for p, c in zip(grey, grey[1:])]


def stream_pairs(stream, frames):
    out = []
    for i, frame in enumerate(frames):
        result = stream.run(frame[None], maps=True)
        if i:
            out.append((result[0].motion, result[0].cost))
    return out


def assert_exact(stream, frames, geometry):
    for (ref_motion, ref_cost), (motion, cost) in zip(reference_pairs(frames, geometry), stream_pairs(stream, frames)):
        assert motion.dtype == np.int32 and cost.dtype == np.int32
        np.testing.assert_array_equal(motion, ref_motion)
        np.testing.assert_array_equal(cost, ref_cost)


# -- names --------------------------------------------------------------------------------------

def test_probe_lists_devices_gpus_first_then_the_alias():
    assert NAMES[-1] == "opencl" and len(CONCRETE) >= 1
    kinds = [get_backend(n).kind for n in CONCRETE]
    assert kinds == sorted(kinds, key=lambda k: k != "gpu"), kinds
    for name in CONCRETE:
        assert OpenCLBackend.open(name).name == name
    assert set(NAMES) <= set(bbme.backends())


def test_alias_opens_the_first_gpu_else_the_first_cpu():
    backend = OpenCLBackend.open("opencl")
    assert backend.name == FIRST and backend is OpenCLBackend.open(FIRST)
    detector = bbme.Detector(backend="opencl", scale=1)
    assert detector.backend == FIRST


def test_kind_and_description_follow_the_device():
    for name in CONCRETE:
        backend = get_backend(name)
        device = backend.device
        assert backend.kind == ("gpu" if device.type & cl.device_type.GPU else "cpu")
        assert device.name.strip() in backend.description
        assert backend.platform.name.strip() in backend.description


@pytest.mark.parametrize("name", ["opencl:", "opencl:0", "opencl:a:0", "opencl:0:b", "opencl:0:0:0",
                                  "opencl:-1:0", "opencl: 0:0", "opencl:0x1:0"])
def test_malformed_names(name):
    with pytest.raises(ValueError, match=r"'opencl' or 'opencl:P:D'") as info:
        OpenCLBackend.open(name)
    assert repr(name) in str(info.value)


@pytest.mark.parametrize("name", ["opencl:99:0", "opencl:0:99"])
def test_out_of_range_names_list_what_exists(name):
    with pytest.raises(BackendUnavailableError) as info:
        OpenCLBackend.open(name)
    assert name in str(info.value)
    for existing in CONCRETE:
        assert existing in str(info.value)


def test_without_pyopencl_probe_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyopencl", None)  # makes `import pyopencl` raise ImportError
    names, reasons = OpenCLBackend.probe()
    assert names == [] and INSTALL_HINT in reasons["opencl"]
    with pytest.raises(BackendUnavailableError, match="pocl-binary-distribution"):
        OpenCLBackend.open("opencl:0:0")


@pytest.mark.parametrize("failure", ["empty", "not-found"])
def test_without_platform_probe_says_what_to_install(monkeypatch, failure):
    def no_platforms():
        if failure == "empty":
            return []
        raise cl.LogicError("clGetPlatformIDs failed: PLATFORM_NOT_FOUND_KHR")

    monkeypatch.setattr(cl, "get_platforms", no_platforms)
    names, reasons = OpenCLBackend.probe()
    assert names == [] and "no OpenCL platform" in reasons["opencl"] and INSTALL_HINT in reasons["opencl"]
    with pytest.raises(BackendUnavailableError, match="no OpenCL platform"):
        OpenCLBackend.open("opencl")


def test_a_device_that_cannot_compile_is_left_out_with_the_compilers_words(monkeypatch):
    """A listed device whose compiler fails (PoCL's LLVM on a CPU newer than itself) is not offered."""
    family = sys.modules[OpenCLBackend.__module__]
    real_program = cl.Program

    class FailingProgram:
        def build(self, *args, **kwargs):
            raise cl.RuntimeError("clBuildProgram failed: BUILD_PROGRAM_FAILURE\nerror: unknown target CPU 'generic'")

    def program(context, *args, **kwargs):
        if context.devices[0].int_ptr == broken.int_ptr:
            return FailingProgram()
        return real_program(context, *args, **kwargs)

    broken = cl.get_platforms()[0].get_devices()[0]
    monkeypatch.setattr(cl, "Program", program)
    monkeypatch.setattr(family, "_COMPILE_FAULTS", {})
    monkeypatch.setattr(OpenCLBackend, "_opened", {})
    names, reasons = OpenCLBackend.probe()
    assert "opencl:0:0" not in names
    assert "unknown target CPU 'generic'" in reasons["opencl:0:0"]
    with pytest.raises(BackendUnavailableError, match="unknown target CPU"):
        OpenCLBackend.open("opencl:0:0")
    if len(names) > 1:  # another device compiles: the alias opens it
        assert OpenCLBackend.open("opencl").name == names[0]
    else:
        with pytest.raises(BackendUnavailableError, match="cannot run"):
            OpenCLBackend.open("opencl")


def test_no_gpu_is_reported_where_there_is_none():
    has_gpu = any(get_backend(n).kind == "gpu" for n in CONCRETE)
    assert ("opencl:gpu" in REASONS) == (not has_gpu)


# -- variants -----------------------------------------------------------------------------------

def test_variant_listing_and_default_by_device_kind():
    for name in CONCRETE:
        listed = bbme.variants(name)
        assert sorted(listed) == sorted(VARIANTS)
        assert listed[0] == ("tiled" if get_backend(name).kind == "gpu" else "cpu")
    with pytest.raises(ValueError, match=r"variant must be one of .*'fastest'"):
        bbme.Detector(backend=FIRST, variant="fastest")


# -- programs and kernels -----------------------------------------------------------------------

def test_programs_are_cached_per_context_source_and_geometry():
    backend = get_backend(FIRST)
    defines = {"HEIGHT": 16, "WIDTH": 24, "CHANNELS": 1, "SCALE": 1, "PROC_H": 16, "PROC_W": 24,
               "PITCH": 64, "PAD": 0, "BLOCK_SIZE": 8, "SEARCH_RANGE": 3, "SEARCH_EXTENT": 3,
               "GRID_H": 2, "GRID_W": 3, "BINS": 4, "MAPS_PLANES": 4}
    first = stream_module.build_program(backend.context, "opencl_naive.cl", defines)
    count = stream_module.cached_program_count(backend.context)
    assert stream_module.build_program(backend.context, "opencl_naive.cl", dict(reversed(defines.items()))) is first
    assert stream_module.cached_program_count(backend.context) == count
    other_geometry = stream_module.build_program(backend.context, "opencl_naive.cl", dict(defines, SEARCH_RANGE=4))
    assert other_geometry is not first
    other_context = cl.Context([backend.device])
    assert stream_module.cached_program_count(other_context) == 0
    assert stream_module.build_program(other_context, "opencl_naive.cl", defines) is not first
    assert stream_module.cached_program_count(other_context) == 1


def test_a_second_stream_of_the_same_geometry_builds_nothing(monkeypatch):
    backend = get_backend(FIRST)
    geometry = Params(block_size=8, search_range=4, scale=1).geometry((32, 48))
    backend.open_stream(geometry, variant="cpu").close()

    def no_build(*args, **kwargs):
        raise AssertionError("a program was built although one is cached")

    monkeypatch.setattr(stream_module.cl, "Program", no_build)
    backend.open_stream(geometry, variant="cpu").close()


@pytest.mark.parametrize("variant", VARIANTS)
def test_processing_builds_and_allocates_nothing(monkeypatch, variant):
    clip = SyntheticClip(4, height=64, width=96, seed=2)
    detector = bbme.Detector(backend=FIRST, variant=variant, block_size=8, search_range=6, scale=1)
    detector.process(clip[0])
    start = detector.memory()

    def forbidden(*args, **kwargs):
        raise AssertionError("built or allocated while processing frames")

    for name in ("Program", "Kernel", "Buffer"):
        monkeypatch.setattr(stream_module.cl, name, forbidden)
    for i in range(1, 4):
        assert detector.process(clip[i]) is not None
    assert detector.memory() == start


# -- memory and lifetime ------------------------------------------------------------------------

@pytest.mark.parametrize("variant", VARIANTS)
def test_memory_is_constant_and_scales_with_the_batch(variant):
    backend = get_backend(FIRST)
    geometry = Params(block_size=8, search_range=8, scale=2).geometry((96, 128, 3))
    clip = SyntheticClip(6, height=96, width=128, seed=1)
    one = backend.open_stream(geometry, variant=variant, batch=1)
    three = backend.open_stream(geometry, variant=variant, batch=3)
    start = one.memory()
    assert start["device"] > 0 and start["host"] > 0
    for frame in clip:
        one.run(frame[None], maps=False)
        three.run(np.stack([frame] * 3), maps=True)
    assert one.memory() == start
    # Everything but the compiled kernels is per stream of the batch.
    assert three.memory()["device"] == 3 * start["device"]
    assert three.memory()["host"] == 3 * start["host"]
    one.close()
    three.close()


def test_close_releases_and_refuses_further_steps():
    backend = get_backend(FIRST)
    geometry = Params(block_size=4, search_range=2, scale=1).geometry((16, 16))
    stream = backend.open_stream(geometry, variant="naive")
    stream.run(np.zeros((1, 16, 16), np.uint8))
    stream.close()
    assert stream.memory() == {"device": 0, "host": 0}
    stream.close()  # twice is harmless
    with pytest.raises(RuntimeError, match="closed"):
        stream.upload(np.zeros((1, 16, 16), np.uint8))


@pytest.mark.parametrize("frames, error, words", [
    (np.zeros((2, 16, 16), np.uint8), ValueError, ["frames", "(1, 16, 16)", "(2, 16, 16)"]),
    (np.zeros((1, 16, 16, 3), np.uint8), ValueError, ["frames", "(1, 16, 16, 3)"]),
    (np.zeros((1, 16, 16), np.int16), TypeError, ["frames", "uint8", "int16"]),
    ([[0] * 16] * 16, TypeError, ["frames", "numpy.ndarray", "list"]),
])
def test_stream_upload_validates_before_any_device_work(frames, error, words):
    stream = get_backend(FIRST).open_stream(Params(block_size=4, search_range=2, scale=1).geometry((16, 16)), variant="cpu")
    with pytest.raises(error) as info:
        stream.upload(frames)
    for word in words:
        assert word in str(info.value)
    stream.close()


# -- each variant's internal paths, against the reference ---------------------------------------

def noise_then_shift(rng, shape, shift, count=3):
    base = rng.integers(0, 256, shape, dtype=np.uint8)
    frames = [base]
    for _ in range(count - 1):
        frames.append(np.roll(frames[-1], shift, axis=1))
    frames.append(rng.integers(0, 256, shape, dtype=np.uint8))
    return frames


def processed_frames(stream):
    """The current processed frames as (batch, rows the search reads, proc_width) uint8."""
    g = stream.geometry
    buffer = stream.processed[stream._slot]
    host = np.empty(buffer.size, np.uint8)
    cl.enqueue_copy(stream.queue, host, buffer)
    rows = host.reshape(stream.batch, g.proc_height, stream.pitch)
    return rows[:, :g.grid_height * g.block_size, stream.pad:stream.pad + g.proc_width]


def rounding_ties():
    """Every BGR pixel whose weighted sum is exactly half way between two grey levels, (n, 3) uint8."""
    weight_b, weight_g, weight_r = reference.GREY_WEIGHTS
    modulus = 1 << reference.GREY_SHIFT
    blue, green = (a.ravel() for a in np.meshgrid(np.arange(256), np.arange(256), indexing="ij"))
    # weight_r is odd, hence invertible modulo 2**GREY_SHIFT: solve for red.
    red = (modulus // 2 - weight_b * blue - weight_g * green) * pow(weight_r, -1, modulus) % modulus
    keep = red < 256
    return np.stack([blue[keep], green[keep], red[keep]], axis=1).astype(np.uint8)


@pytest.mark.parametrize("scale", [1, 2, 3, 4, 8])
@pytest.mark.parametrize("channels", [1, 3])
def test_preprocess_paths(scale, channels):
    # Widths cropped by the scale and with processed rows that end in a partial vector group,
    # so both the vector and the per-pixel paths of the CPU kernel run; two streams.
    rng = np.random.default_rng(scale * 10 + channels)
    proc_width = 4 * (8 // scale if 8 % scale == 0 else 1) + 3
    shape = (scale * 13 + scale - 1, scale * proc_width + scale - 1) + ((3,) if channels == 3 else ())
    geometry = Params(block_size=4, search_range=3, scale=scale).geometry(shape)
    stream = get_backend(FIRST).open_stream(geometry, variant="cpu", batch=2)
    frames = rng.integers(0, 256, (2,) + shape, dtype=np.uint8)
    frames[0, :scale, :scale] = 255  # the brightest box rounds to 255
    if channels == 3:
        ties = rounding_ties()  # every pixel of stream 1 on the grey formula's rounding boundary
        frames[1] = ties[rng.integers(0, len(ties), shape[:2])]
    stream.upload(frames)
    stream.preprocess()
    stream.synchronize()
    got = processed_frames(stream)
    for b in range(2):
        np.testing.assert_array_equal(got[b], reference.preprocess(frames[b], scale)[:got.shape[1]])
    stream.close()


@pytest.mark.parametrize("block_size, search_range, width", [
    (16, 32, 200),   # the 16-bit path, one pass of 5 candidate vectors
    (8, 150, 400),   # 19 candidate vectors: 3 passes
    (12, 9, 100),    # a block size outside the vectorised 8/16, 16-bit lanes
    (24, 10, 150),   # 32-bit lanes
    (1, 4, 30),      # one-pixel blocks
])
def test_cpu_variant_paths(block_size, search_range, width):
    rng = np.random.default_rng(block_size * 1000 + search_range)
    shape = (block_size * 3 + 1, width)
    geometry = Params(block_size=block_size, search_range=search_range, scale=1).geometry(shape)
    stream = get_backend(FIRST).open_stream(geometry, variant="cpu")
    assert_exact(stream, noise_then_shift(rng, shape, 3), geometry)


@pytest.mark.parametrize("block_size, search_range, layout", [
    (8, 16, (2, 1, 1)),     # the paper setting: 33 candidates, the last one by rows
    (8, 19, (2, 1, 7)),     # 39: seven by rows
    (16, 7, (1, 0, 15)),    # 15: no vector at all
    (16, 32, (4, 1, 1)),    # 65: the HD settings
    (16, 100, (6, 2, 9)),   # 201: two passes of six vectors, then nine by rows
])
def test_cpu_variant_searches_the_last_candidates_by_rows(block_size, search_range, layout):
    stream_shape = (block_size * 2, 16 * block_size + 5)
    geometry = Params(block_size=block_size, search_range=search_range, scale=1).geometry(stream_shape)
    stream = get_backend(FIRST).open_stream(geometry, variant="cpu")
    assert stream._layout() == layout
    rng = np.random.default_rng(block_size + search_range)
    base = rng.integers(0, 256, stream_shape, dtype=np.uint8)
    extent = stream.search_extent
    # A shift onto the last candidate (motion -extent), then back by the full range and a
    # texture of period 16 (ties between candidates 16 apart), then noise.
    periodic = np.tile(rng.integers(0, 256, (stream_shape[0], 16), dtype=np.uint8), (1, stream_shape[1] // 16 + 1))
    frames = [base, np.roll(base, -extent, axis=1), base, periodic[:, :stream_shape[1]],
              periodic[:, 3:stream_shape[1] + 3], rng.integers(0, 256, stream_shape, dtype=np.uint8)]
    assert_exact(stream, frames, geometry)
    stream.close()


@pytest.mark.parametrize("shape, scale, block_size, search_range", [
    ((48, 100, 3), 2, 8, 16),   # BGR, partial vector groups at the end of the processed rows
    ((37, 61), 1, 4, 9),        # grey, rows and columns beyond the block grid
    ((72, 96, 3), 3, 8, 5),     # a scale the vector path does not take
])
def test_cpu_variant_whole_frame_launch_equals_the_steps(shape, scale, block_size, search_range):
    # On CPU devices run() does steps 1-4 in one launch; the steps one by one launch the
    # separate kernels. Both must give the same results, maps included, for every stream.
    backend = get_backend(FIRST)
    geometry = Params(block_size=block_size, search_range=search_range, scale=scale).geometry(shape)
    fused = backend.open_stream(geometry, variant="cpu", batch=2)
    steps = backend.open_stream(geometry, variant="cpu", batch=2)
    assert bool(fused._whole_frame) == (backend.kind == "cpu")
    rng = np.random.default_rng(scale)
    clips = [noise_then_shift(rng, shape, s, count=4) for s in (3, -5)]
    for frames in zip(*clips):
        batch = np.stack(frames)
        got, expected = fused.run(batch, maps=True), Stream.run(steps, batch, maps=True)
        if expected is None:
            assert got is None
            continue
        for g, e in zip(got, expected):
            for field in ("histogram", "projection", "column_top", "column_bottom", "motion", "cost", "mask",
                          "motion_image"):
                np.testing.assert_array_equal(getattr(g, field), getattr(e, field))
            assert g.threshold == e.threshold
    fused.close()
    steps.close()


@pytest.mark.parametrize("budget", [None, 100, 40])
def test_tiled_variant_stages_rows_in_chunks_when_local_memory_is_short(monkeypatch, budget):
    monkeypatch.setattr(TiledStream, "LOCAL_MEMORY_BUDGET", budget)
    rng = np.random.default_rng(7)
    shape = (33, 90)
    geometry = Params(block_size=8, search_range=7, scale=1).geometry(shape)
    stream = get_backend(FIRST).open_stream(geometry, variant="tiled")
    tiling = stream.match_defines()
    if budget is not None:
        assert tiling["CHUNK_ROWS"] < 8
    assert_exact(stream, noise_then_shift(rng, shape, -2), geometry)


def test_tiled_variant_refuses_a_strip_beyond_local_memory(monkeypatch):
    monkeypatch.setattr(TiledStream, "LOCAL_MEMORY_BUDGET", 10)
    geometry = Params(block_size=8, search_range=7, scale=1).geometry((16, 90))
    with pytest.raises(ValueError, match="variant 'tiled' cannot stage"):
        get_backend(FIRST).open_stream(geometry, variant="tiled")


def test_pruned_variant_is_exact_whatever_its_first_guess():
    # Steady motion makes the previous frame's motion a perfect guess; then a change of
    # direction and pure noise make it a wrong one.
    rng = np.random.default_rng(3)
    shape = (48, 160)
    base = rng.integers(0, 256, shape, dtype=np.uint8)
    frames = [base, np.roll(base, 4, axis=1), np.roll(base, 8, axis=1), np.roll(base, 5, axis=1),
              rng.integers(0, 256, shape, dtype=np.uint8), np.full(shape, 9, np.uint8)]
    geometry = Params(block_size=8, search_range=12, scale=1).geometry(shape)
    stream = get_backend(FIRST).open_stream(geometry, variant="pruned")
    assert_exact(stream, frames, geometry)
    # After a reset the stale motion field is only a guess, never a result.
    stream.reset()
    assert_exact(stream, frames[::-1], geometry)


@pytest.mark.parametrize("variant", VARIANTS)
def test_batch_streams_stay_independent(variant):
    rng = np.random.default_rng(5)
    shape = (40, 72, 3)
    geometry = Params(block_size=4, search_range=5, scale=2).geometry(shape)
    streams = [noise_then_shift(rng, shape, s, count=3) for s in (2, -4, 0)]
    stream = get_backend(FIRST).open_stream(geometry, variant=variant, batch=3)
    batched = [stream.run(np.stack(frames), maps=True) for frames in zip(*streams)][1:]
    for s, frames in enumerate(streams):
        for (ref_motion, ref_cost), outputs in zip(reference_pairs(frames, geometry), batched):
            np.testing.assert_array_equal(outputs[s].motion, ref_motion)
            np.testing.assert_array_equal(outputs[s].cost, ref_cost)
            ref = reference.reduce(ref_motion, geometry.search_range)
            np.testing.assert_array_equal(outputs[s].histogram, ref["histogram"])
            assert outputs[s].threshold == ref["threshold"]
            np.testing.assert_array_equal(outputs[s].projection, ref["projection"])
    stream.close()


# -- confidence streams: programs, buffers, each variant's paths ---------------------------------

def confidence_pairs(frames, geometry):
    """(motion, cost, second, texture) of the reference for each consecutive pair of frames."""
    grey = [reference.preprocess(f, geometry.scale) for f in frames]
    s, r = geometry.block_size, geometry.search_range
    out = []
    for prev, cur in zip(grey, grey[1:]):
        motion, cost = reference.block_match(prev, cur, s, r)
        out.append((motion, cost, reference.runner_up(prev, cur, motion, s, r), reference.texture(cur, s)))
    return out


def assert_confidence_exact(stream, frames, geometry, *, maps=False):
    outputs = [stream.run(frame[None], maps=maps) for frame in frames][1:]
    for expected, outs in zip(confidence_pairs(frames, geometry), outputs):
        for name, want in zip(("motion", "cost", "second", "texture"), expected):
            got = getattr(outs[0], name)
            assert got.dtype == np.int32 and got.shape == want.shape, name
            np.testing.assert_array_equal(got, want, err_msg=name)


@pytest.fixture
def gpu_shaped(monkeypatch):
    """Streams of the first device built as for a GPU (work-group reductions, per-block texture,
    no whole-frame launch, vload/vstore), so that PoCL runs the GPU-shaped kernels."""
    monkeypatch.setattr(get_backend(FIRST), "kind", "gpu")


@pytest.mark.parametrize("variant", VARIANTS)
def test_confidence_code_is_compiled_for_confidence_streams_only(variant):
    backend = get_backend(FIRST)
    geometry = Params(block_size=8, search_range=6, scale=1).geometry((32, 64))
    paper = backend.open_stream(geometry, variant=variant)
    confident = backend.open_stream(geometry, variant=variant, confidence=True)
    assert "CONFIDENCE" not in paper.geometry_defines() and paper.geometry_defines()["MAPS_PLANES"] == 4
    defines = confident.geometry_defines()
    assert defines["CONFIDENCE"] == 1 and defines["MAPS_PLANES"] == 7
    assert (defines["RANK_BITS"], bool(defines["WIDE_KEYS"])) == stream_module.key_format(8, 6) == (4, False)
    # The paper stream has no texture launch; the confidence stream one per processed buffer.
    assert paper._texture == [] and len(confident._texture) == 2
    names = {launch.kernel.function_name for launch in confident.launches()}
    assert names & {"texture", "texture_rows"}
    paper.close()
    confident.close()


def test_key_format_switches_to_64_bits_exactly_when_32_overflow():
    for block_size in (1, 8, 16, 64, 90, 128, 181, 2048):
        for extent in (0, 1, 2, 255, 300, 4096):
            bits, wide = stream_module.key_format(block_size, extent)
            assert 2 * extent < 2 ** bits and (bits == 0 or 2 * extent >= 2 ** (bits - 1))
            largest = (255 * block_size * block_size << bits) | (2 ** bits - 1)
            assert wide == (largest >= 2**32 - 1), (block_size, extent)
    assert stream_module.key_format(128, 300) == (10, False)
    assert stream_module.key_format(181, 300) == (10, True)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("maps", [False, True])
def test_confidence_stream_reads_its_maps_in_one_copy(monkeypatch, variant, maps):
    backend = get_backend(FIRST)
    geometry = Params(block_size=4, search_range=5, scale=1).geometry((24, 60))
    stream = backend.open_stream(geometry, variant=variant, batch=2, confidence=True)
    paper = backend.open_stream(geometry, variant=variant, batch=2)
    frames = np.random.default_rng(1).integers(0, 256, (2, 2, 24, 60), dtype=np.uint8)
    for s in (stream, paper):
        s.run(frames[0])
    reads = []
    original = stream_module.cl.enqueue_copy

    def counting(queue, dest, src, **kwargs):
        if isinstance(dest, np.ndarray):
            reads.append(dest.nbytes)
        return original(queue, dest, src, **kwargs)

    monkeypatch.setattr(stream_module.cl, "enqueue_copy", counting)
    stream.upload(frames[1])
    stream.preprocess()
    stream.match()
    stream.reduce()
    outputs = stream.download(maps)
    # The small results, then all seven planes of both streams in one read.
    assert len(reads) == 2 and reads[1] == 4 * 2 * 7 * geometry.grid_height * geometry.grid_width
    assert all(o.second is not None and o.texture is not None and o.vertical_texture is not None
               and o.motion is not None for o in outputs)
    assert all((o.mask is not None) == maps for o in outputs)
    reads.clear()
    paper.upload(frames[1])
    paper.preprocess()
    paper.match()
    paper.reduce()
    paper.download(False)
    assert len(reads) == 1  # a paper stream without maps reads the small results only
    stream.close()
    paper.close()


@pytest.mark.parametrize("variant", VARIANTS)
def test_confidence_on_gpu_shaped_kernels(gpu_shaped, variant):
    backend = get_backend(FIRST)
    rng = np.random.default_rng(17)
    for shape, block_size, search_range, scale in (((40, 100, 3), 8, 16, 2), ((37, 61), 4, 9, 1),
                                                     ((26, 24), 8, 40, 1), ((20, 30), 1, 2, 1)):
        geometry = Params(block_size=block_size, search_range=search_range, scale=scale).geometry(shape)
        stream = backend.open_stream(geometry, variant=variant, confidence=True)
        assert stream.is_gpu and {launch.kernel.function_name for launch in stream._texture} == {"texture"}
        assert "UNALIGNED_VECTOR_LOADS" not in stream.geometry_defines()
        assert_confidence_exact(stream, noise_then_shift(rng, shape, 3), geometry, maps=True)
        stream.close()


@pytest.mark.parametrize("variant", VARIANTS)
def test_confidence_with_64_bit_keys(monkeypatch, variant):
    # Forced on a small geometry: the same results as the 32-bit keys (and the reference).
    monkeypatch.setattr(stream_module.OpenCLStream, "WIDE_KEYS", True)
    rng = np.random.default_rng(23)
    for shape, block_size, search_range in (((24, 90), 8, 16), ((20, 60), 4, 1), ((32, 130), 16, 32)):
        geometry = Params(block_size=block_size, search_range=search_range, scale=1).geometry(shape)
        stream = get_backend(FIRST).open_stream(geometry, variant=variant, confidence=True)
        assert stream.geometry_defines()["WIDE_KEYS"] == 1
        assert_confidence_exact(stream, noise_then_shift(rng, shape, -2), geometry)
        stream.close()


@pytest.mark.filterwarnings("ignore:Non-empty compiler output")  # PoCL cannot unroll the loops over 181 pixels
def test_confidence_with_keys_beyond_32_bits():
    # S = 181 and R = 300: SADs of 24 bits and ranks of 10 need 64-bit keys. Maximal SADs that all tie.
    geometry = Params(block_size=181, search_range=300, scale=1).geometry((181, 700))
    stream = get_backend(FIRST).open_stream(geometry, variant="cpu", confidence=True)
    assert stream.geometry_defines()["WIDE_KEYS"] == 1
    frames = [np.zeros((181, 700), np.uint8), np.full((181, 700), 255, np.uint8)]
    assert_confidence_exact(stream, frames, geometry)
    stream.close()


@pytest.mark.parametrize("block_size, search_range, width", [
    (16, 32, 200), (8, 150, 400), (12, 9, 100), (24, 10, 150), (1, 4, 30),
    (8, 16, 16 * 8 + 5), (8, 19, 16 * 8 + 5), (16, 7, 16 * 16 + 5), (16, 100, 16 * 16 + 5),
])
def test_cpu_variant_confidence_paths(block_size, search_range, width):
    # The cpu variant's passes, lane widths and candidates searched by rows, with periodic
    # textures (runners-up 16 candidates away, in the same lane) and a shift onto the last candidate.
    rng = np.random.default_rng(block_size * 100 + search_range)
    shape = (block_size * 2 + 1, width)
    geometry = Params(block_size=block_size, search_range=search_range, scale=1).geometry(shape)
    stream = get_backend(FIRST).open_stream(geometry, variant="cpu", confidence=True)
    base = rng.integers(0, 256, shape, dtype=np.uint8)
    periodic = np.tile(rng.integers(0, 256, (shape[0], 16), dtype=np.uint8), (1, width // 16 + 2))
    frames = [base, np.roll(base, -stream.search_extent, axis=1), base, periodic[:, :width],
              periodic[:, 3:width + 3], periodic[:, 11:width + 11], rng.integers(0, 256, shape, dtype=np.uint8)]
    assert_confidence_exact(stream, frames, geometry)
    stream.close()


def test_cpu_variant_whole_frame_launch_equals_the_steps_for_confidence():
    backend = get_backend(FIRST)
    geometry = Params(block_size=8, search_range=16, scale=2).geometry((48, 100, 3))
    fused = backend.open_stream(geometry, variant="cpu", batch=2, confidence=True)
    steps = backend.open_stream(geometry, variant="cpu", batch=2, confidence=True)
    rng = np.random.default_rng(9)
    clips = [noise_then_shift(rng, (48, 100, 3), s, count=4) for s in (3, -5)]
    for frames in zip(*clips):
        batch = np.stack(frames)
        got, expected = fused.run(batch, maps=False), Stream.run(steps, batch, maps=False)
        if expected is None:
            continue
        for g, e in zip(got, expected):
            for field in ("motion", "cost", "second", "texture", "histogram", "projection"):
                np.testing.assert_array_equal(getattr(g, field), getattr(e, field))
    fused.close()
    steps.close()


@pytest.mark.parametrize("budget", [None, 40])
def test_tiled_variant_confidence_in_row_chunks(monkeypatch, budget):
    monkeypatch.setattr(TiledStream, "LOCAL_MEMORY_BUDGET", budget)
    geometry = Params(block_size=8, search_range=7, scale=1).geometry((33, 90))
    stream = get_backend(FIRST).open_stream(geometry, variant="tiled", confidence=True)
    assert_confidence_exact(stream, noise_then_shift(np.random.default_rng(2), (33, 90), -2), geometry)
    stream.close()


def test_pruned_variant_confidence_whatever_its_first_guess():
    rng = np.random.default_rng(3)
    shape = (48, 160)
    base = rng.integers(0, 256, shape, dtype=np.uint8)
    period = np.tile(np.tile(np.array([10, 200, 90], np.uint8), 54)[:160], (48, 1))
    frames = [base, np.roll(base, 4, axis=1), np.roll(base, 8, axis=1), np.roll(base, 5, axis=1),
              rng.integers(0, 256, shape, dtype=np.uint8), np.full(shape, 9, np.uint8), period, np.roll(period, 1, axis=1)]
    geometry = Params(block_size=8, search_range=12, scale=1).geometry(shape)
    stream = get_backend(FIRST).open_stream(geometry, variant="pruned", confidence=True)
    assert_confidence_exact(stream, frames, geometry)
    stream.reset()
    assert_confidence_exact(stream, frames[::-1], geometry)
    stream.close()


@pytest.mark.parametrize("variant", VARIANTS)
def test_confidence_memory_scales_with_the_batch_and_processing_allocates_nothing(monkeypatch, variant):
    backend = get_backend(FIRST)
    geometry = Params(block_size=8, search_range=8, scale=2).geometry((96, 128, 3))
    clip = SyntheticClip(4, height=96, width=128, seed=1)
    one = backend.open_stream(geometry, variant=variant, batch=1, confidence=True)
    three = backend.open_stream(geometry, variant=variant, batch=3, confidence=True)
    paper = backend.open_stream(geometry, variant=variant, batch=1)
    start = one.memory()
    # Three more int32 planes per block than a paper stream, on the device and in the host mirror.
    grid = geometry.grid_height * geometry.grid_width
    assert start["device"] - paper.memory()["device"] == 3 * 4 * grid
    assert start["host"] - paper.memory()["host"] == 3 * 4 * grid

    def forbidden(*args, **kwargs):
        raise AssertionError("built or allocated while processing frames")

    one.run(clip[0][None])
    for name in ("Program", "Kernel", "Buffer"):
        monkeypatch.setattr(stream_module.cl, name, forbidden)
    for frame in clip:
        one.run(frame[None], maps=False)
        three.run(np.stack([frame] * 3), maps=True)
    assert one.memory() == start
    assert three.memory()["device"] == 3 * start["device"] and three.memory()["host"] == 3 * start["host"]
    for s in (one, three, paper):
        s.close()
