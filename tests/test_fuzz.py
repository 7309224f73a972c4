"""Inputs fuzzed: every call raises the documented error or returns exactly what the reference returns.

Each example draws an entry point (``bbme.block_match``, or a ``Detector``
fed three frames), parameter values (valid, out of range, of the wrong type),
a kernel variant (or a wrong name), and inputs of every kind: shapes, dtypes
and memory layouts (C and Fortran order, strided and negative-stride views,
read-only arrays, views into larger arrays), lists and tuples instead of arrays. The same call goes to the
NumPy reference and to the backend under test: both must raise the same
``TypeError``/``ValueError`` with the same message, or both return equal
results. Nothing may crash the interpreter.

The full run (``pytest -m fuzz``, not in the default run) draws
``BBME_FUZZ_EXAMPLES`` examples per backend, 10,000 by default; the default
run draws a few per backend so that the fuzzer itself stays working.
Examples are derandomized: the same examples in every run and process
(Hypothesis seeds them from the test's name, not from ``hash()``).
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import bbme
from bbme.backends import get_backend

FULL_EXAMPLES = int(os.environ.get("BBME_FUZZ_EXAMPLES", "10000"))
SMOKE_EXAMPLES = 15

#: Valid geometries the examples draw from, (H, W, S, R, scale): kernels compile once per
#: geometry on OpenCL, so the valid ones come from this list; invalid sizes are drawn freely.
GEOMETRIES = [
    (8, 8, 8, 4, 1), (9, 17, 1, 3, 1), (16, 40, 4, 0, 1), (24, 24, 8, 40, 1), (30, 61, 5, 7, 1),
    (33, 50, 8, 16, 2), (48, 64, 8, 6, 1), (40, 71, 4, 6, 3), (64, 96, 16, 12, 2), (45, 100, 7, 9, 1),
]

#: What each parameter may be drawn as besides its valid values.
BAD_INTS = [0, -1, -2**40, 2**40, 8.0, 2.5, True, False, None, "8", np.float32(4), float("nan")]

ARRAY_LAYOUTS = ["c", "fortran", "strided", "negative", "readonly", "view"]
BAD_DTYPES = [np.int8, np.uint16, np.int32, np.int64, np.float32, np.float64, np.bool_, np.complex64]


def kernel_backends() -> list[str]:
    """Concrete bit-exact kernel backends usable here (aliases such as ``opencl`` left out)."""
    names = []
    for name in bbme.backends():
        backend = get_backend(name)
        if backend.exact and backend.family != "numpy" and backend.name == name:
            names.append(name)
    return names


BACKENDS = kernel_backends()


def laid_out(data, values: np.ndarray):
    """``values`` in a drawn memory layout: the same numbers, stored another way."""
    layout = data.draw(st.sampled_from(ARRAY_LAYOUTS), label="layout")
    if layout == "fortran":
        return np.asfortranarray(values)
    if layout == "strided":
        big = np.zeros((values.shape[0] * 2, *values.shape[1:]), values.dtype)
        big[::2] = values
        return big[::2]
    if layout == "negative":
        return np.ascontiguousarray(values[::-1, ::-1])[::-1, ::-1]
    if layout == "readonly":
        values = values.copy()
        values.flags.writeable = False
        return values
    if layout == "view":
        big = np.zeros((values.shape[0] + 3, values.shape[1] + 5, *values.shape[2:]), values.dtype)
        big[2:2 + values.shape[0], 1:1 + values.shape[1]] = values
        return big[2:2 + values.shape[0], 1:1 + values.shape[1]]
    return values


def frame_array(data, height: int, width: int, *, grey_only: bool, broken: bool):
    """A frame of (height, width), in a drawn layout; when ``broken``, of a wrong shape, dtype or rank."""
    shape = [height, width]
    if not grey_only and data.draw(st.booleans(), label="colour"):
        shape.append(3)
    kind = data.draw(st.sampled_from(["channels", "rank", "empty", "dtype", "tiny", "list", "tuple"]),
                     label="broken") if broken else "valid"
    if kind == "channels":
        shape = [height, width, data.draw(st.sampled_from([1, 2, 4, 5]))]
    elif kind == "rank":
        shape = data.draw(st.sampled_from([[width], [1, height, width], [2, height, width, 3], []]))
    elif kind == "empty":
        shape = [0, width] if data.draw(st.booleans()) else [height, 0]
    elif kind == "tiny":
        shape = [data.draw(st.integers(1, 7)), data.draw(st.integers(1, 7))]
    seed = data.draw(st.integers(0, 2**32 - 1), label="seed")
    values = np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)
    if kind == "dtype":
        dtype = data.draw(st.sampled_from(BAD_DTYPES))
        values = values.astype(dtype)
        if np.dtype(dtype).kind == "f" and values.size and data.draw(st.booleans()):
            values.flat[0] = np.nan
    if kind in ("list", "tuple"):
        return values.tolist() if kind == "list" else tuple(values.tolist())
    if values.ndim < 2:
        return values
    return laid_out(data, values)


def param(data, valid: int, name: str, broken: bool):
    """``valid`` (as an int or a NumPy integer), or, when ``broken``, a value of the wrong type or range."""
    if broken:
        return data.draw(st.sampled_from(BAD_INTS), label=name)
    return data.draw(st.sampled_from([valid, valid, np.int64(valid), np.uint16(valid)]), label=name)


def what_is_broken(data, names: list[str]) -> str | None:
    """Most examples are valid throughout (their results are compared); the others break one thing."""
    return data.draw(st.sampled_from([None] * len(names) + names), label="broken")


def outcome(call):
    """``("ok", value)`` or ``("error", type, message)``; TypeError and ValueError only."""
    try:
        return ("ok", call())
    except (TypeError, ValueError) as exc:
        return ("error", type(exc), str(exc))


def same_value(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and a.dtype == b.dtype
                and a.shape == b.shape and np.array_equal(a, b))
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same_value(x, y) for x, y in zip(a, b))
    if isinstance(a, bbme.Result) and isinstance(b, bbme.Result):
        fields = ("frame_index", "threshold", "histogram", "projection", "obstacles", "motion", "cost", "mask",
                  "motion_image", "column_top", "column_bottom")
        return all(same_value(getattr(a, f), getattr(b, f)) for f in fields)
    return a == b


def check_against_reference(reference_call, device_call):
    ref, dev = outcome(reference_call), outcome(device_call)
    event("reference returned" if ref[0] == "ok" else f"reference raised {ref[1].__name__}")
    if ref[0] == "error":
        assert dev[0] == "error", f"the reference raised {ref[1].__name__}: {ref[2]}, the device returned"
        assert dev[1:] == ref[1:], f"different errors: device {dev[1].__name__}: {dev[2]}; reference {ref[2]}"
    else:
        assert dev[0] == "ok", f"the device raised {dev[1].__name__}: {dev[2]}; the reference returned"
        assert same_value(ref[1], dev[1]), "the device's results differ from the reference's"
        return ref[1]
    return None


def variant_for(data, backend: str, broken: bool):
    """A variant of ``backend`` or ``None`` (its default); when ``broken``, a name or type it does not take."""
    if broken:
        return data.draw(st.sampled_from(["nonesuch", "", "NAIVE", 3, b"naive"]), label="variant")
    return data.draw(st.sampled_from([None, *bbme.variants(backend)]), label="variant")


def fuzz_block_match(data, backend: str) -> None:
    height, width, s, r, _ = data.draw(st.sampled_from(GEOMETRIES), label="geometry")
    broken = what_is_broken(data, ["prev", "cur", "block_size", "search_range", "variant", "shape"])
    prev = frame_array(data, height, width, grey_only=True, broken=broken == "prev")
    if data.draw(st.booleans(), label="same frame") and broken != "cur":
        cur = prev
    elif broken == "shape":  # each frame valid, but of two sizes
        cur = frame_array(data, height, width + 1, grey_only=True, broken=False)
    else:
        cur = frame_array(data, height, width, grey_only=True, broken=broken == "cur")
    block_size = param(data, s, "block_size", broken == "block_size")
    search_range = param(data, r, "search_range", broken == "search_range")
    variant = variant_for(data, backend, broken == "variant")
    if broken == "variant":
        with pytest.raises((TypeError, ValueError), match="variant must be"):
            bbme.block_match(prev, cur, block_size=block_size, search_range=search_range, backend=backend,
                             variant=variant)
        event("bad variant rejected")
        return
    check_against_reference(
        lambda: bbme.block_match(prev, cur, block_size=block_size, search_range=search_range),
        lambda: bbme.block_match(prev, cur, block_size=block_size, search_range=search_range, backend=backend,
                                 variant=variant))


def fuzz_detector(data, backend: str) -> None:
    height, width, s, r, scale = data.draw(st.sampled_from(GEOMETRIES), label="geometry")
    broken = what_is_broken(data, ["frame", "block_size", "search_range", "scale", "min_column_blocks", "maps",
                                   "variant"])
    options = dict(block_size=param(data, s, "block_size", broken == "block_size"),
                   search_range=param(data, r, "search_range", broken == "search_range"),
                   scale=param(data, scale, "scale", broken == "scale"),
                   min_column_blocks=param(data, 2, "min_column_blocks", broken == "min_column_blocks"),
                   maps=data.draw(st.sampled_from([1, None, "yes"] if broken == "maps" else [True, False]),
                                  label="maps"))
    variant = variant_for(data, backend, broken == "variant")
    bad_frame = data.draw(st.integers(0, 2), label="which frame") if broken == "frame" else None
    frames = [frame_array(data, height * scale, width * scale, grey_only=False, broken=i == bad_frame)
              for i in range(3)]

    def run(name, variant=None):
        detector = bbme.Detector(backend=name, variant=variant, **options)
        results = []
        for frame in frames:
            got = outcome(lambda: detector.process(frame))  # a rejected frame leaves the stream as it was
            results.append(got[1] if got[0] == "ok" else got[1:])
        return results

    if broken == "variant":
        with pytest.raises((TypeError, ValueError), match="variant must be"):
            run(backend, variant)
        event("bad variant rejected")
        return
    results = check_against_reference(lambda: run("numpy"), lambda: run(backend, variant))
    if results is not None:
        event(f"detector results compared: {sum(isinstance(r, bbme.Result) for r in results)}")


def fuzz_case(data, backend: str) -> None:
    entry = data.draw(st.sampled_from(["block_match", "detector"]), label="entry point")
    (fuzz_block_match if entry == "block_match" else fuzz_detector)(data, backend)


def fuzzer(examples: int):
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None, print_blob=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


@pytest.mark.parametrize("backend", BACKENDS)
@fuzzer(SMOKE_EXAMPLES)
@given(data=st.data())
def test_fuzz_smoke(backend, data):
    fuzz_case(data, backend)


@pytest.mark.fuzz
@pytest.mark.parametrize("backend", BACKENDS)
@fuzzer(FULL_EXAMPLES)
@given(data=st.data())
def test_fuzz(backend, data):
    fuzz_case(data, backend)
