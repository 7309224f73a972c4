"""pytest-benchmark set-up: every backend x kernel variant x configuration usable here.

Run with ``pytest bench`` (the default ``pytest`` run collects ``tests/`` only).
Options choose the matrix::

    pytest bench --bbme-configs paper,1080p --bbme-backends warp:cpu,opencl --bbme-seconds 1

Each benchmark times whole frames (or one step) on frames from
:func:`bbme.benchmark.bench_frames`, with as many rounds as fit its time
budget, and records its fps and target in ``benchmark.extra_info``.
"""

from __future__ import annotations

import pytest

from bbme import benchmark


def pytest_addoption(parser):
    group = parser.getgroup("bbme", "bbme benchmarks")
    group.addoption("--bbme-configs", default="paper,1080p",
                    help=f"comma-separated configurations among {list(benchmark.CONFIGS)} (default paper,1080p)")
    group.addoption("--bbme-backends", default=None,
                    help="comma-separated backend names (default every backend usable here)")
    group.addoption("--bbme-variants", default=None, help="comma-separated kernel variants (default all)")
    group.addoption("--bbme-seconds", default=1.0, type=float, help="time budget of each benchmark (default 1 s)")
    group.addoption("--bbme-batch", default=16, type=int, help="streams of the batched benchmark (default 16)")


def _configs(config) -> list[str]:
    names = [c.strip() for c in config.getoption("--bbme-configs").split(",") if c.strip()]
    bad = [c for c in names if c not in benchmark.CONFIGS]
    if bad:
        raise pytest.UsageError(f"--bbme-configs must be among {list(benchmark.CONFIGS)}, got {bad}")
    return names


def pytest_generate_tests(metafunc):
    config = metafunc.config
    if "engine" in metafunc.fixturenames:
        _, engines = benchmark.select_engines(config.getoption("--bbme-backends"),
                                              config.getoption("--bbme-variants"))
        metafunc.parametrize("engine", engines, ids=[f"{b}/{v}" for b, v in engines])
    if "bench_config" in metafunc.fixturenames:
        names = _configs(config)
        if metafunc.function.__name__.startswith("test_batched"):
            names = [n for n in names if n == benchmark.PAPER]
        metafunc.parametrize("bench_config", [benchmark.CONFIGS[n] for n in names], ids=names)
    if "step" in metafunc.fixturenames:
        metafunc.parametrize("step", benchmark.STEPS)


@pytest.fixture
def bench_seconds(request) -> float:
    return request.config.getoption("--bbme-seconds")


@pytest.fixture
def bench_batch(request) -> int:
    return request.config.getoption("--bbme-batch")
