"""The CPU fixed-cost study (bench/fixed_costs.py) times the detector's own work, piece by piece.

Its pieces stand for ``Detector.process``: the same device commands and the
same host stages, called one by one so that each can be timed. If the
detector gains a launch or a stage and the study does not follow, it times
something else; so the pieces' results must be ``process``'s, exactly.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from bbme import benchmark
from bbme.backends import get_backend

from conftest import kernel_engines

SCRIPT = Path(__file__).resolve().parents[1] / "bench" / "fixed_costs.py"
#: The study's subject: the ``cpu`` variant of an OpenCL CPU device (PoCL in CI).
CPU_OPENCL = [b for b, v in kernel_engines() if b.startswith("opencl") and v == "cpu" and get_backend(b).kind == "cpu"]
pytestmark = pytest.mark.skipif(not CPU_OPENCL, reason="no OpenCL CPU device here (pip install pocl-binary-distribution)")


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("bbme_fixed_costs", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


@pytest.fixture(scope="module")
def frames():
    return benchmark.bench_frames(benchmark.CONFIGS[benchmark.PAPER])[:6]


@pytest.mark.parametrize("maps", [False, True], ids=["no-maps", "maps"])
@pytest.mark.parametrize("preset", ["paper", "default"])
def test_the_pieces_compute_what_process_does(study, frames, preset, maps):
    config = benchmark.CONFIGS[benchmark.PAPER]
    timed, plain = (study.detector_for(CPU_OPENCL[0], preset, maps, config) for _ in range(2))
    timed.process(frames[0])
    plain.process(frames[0])
    stream = study.cpu_stream(timed)
    with stream.profiled(), study.timed_stages(timed) as stage_times:
        for frame in frames[1:]:
            host, events, (outputs, findings) = study.pieces(timed, frame, stage_times)
            result = plain.process(frame)
            np.testing.assert_array_equal(outputs.histogram, result.histogram)
            np.testing.assert_array_equal(findings.projection, result.projection)
            for name in ("motion", "cost", "second", "texture"):
                theirs = getattr(result, name)  # a Result has the maps only with maps=True
                if theirs is not None:
                    np.testing.assert_array_equal(getattr(outputs, name), theirs, err_msg=name)
            assert findings.obstacles == result.obstacles
            assert findings.steering == result.steering
            assert set(host) == set(study.HOST) | set(study.STAGES)
            # Each stage the preset runs, and only those, ran under its own clock.
            ran = set(study.STAGES) if preset == "default" else {"obstacles", "steering"}
            assert {name for name in study.STAGES if host[name] > 0} == ran, host
            assert study.device_times(events)["frame"] > 0
    # The timers are gone again: the stage functions and the trackers' methods are the library's own.
    from bbme.stages import frame as host_stages
    from bbme.stages.egomotion import fit_background

    assert host_stages.fit_background is fit_background
    assert all("update" not in vars(t) for t in timed._stages._trackers or ())
