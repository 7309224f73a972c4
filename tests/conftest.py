"""Shared fixtures: every exact backend x kernel variant usable here, and the shared data folder.

``BBME_REQUIRE_BACKENDS`` (comma-separated backend names, set by CI) turns a
backend that cannot run into a failure instead of a smaller test matrix.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pytest

import bbme
from bbme.backends import get_backend

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def kernel_engines() -> list[tuple[str, str]]:
    """(backend, variant) for every bit-exact kernel backend and variant usable here.

    Aliases (``opencl`` for the concrete ``opencl:P:D`` it opens) are left out:
    they run the same device twice.
    """
    engines = []
    for name in bbme.backends():
        backend = get_backend(name)
        if backend.exact and backend.family != "numpy" and backend.name == name:
            engines.extend((name, variant) for variant in bbme.variants(name))
    return engines


def pytest_generate_tests(metafunc):
    if "engine" in metafunc.fixturenames:
        engines = kernel_engines()
        metafunc.parametrize("engine", engines, ids=[f"{b}/{v}" for b, v in engines])


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real clips not available: {SHARED_DATA} is absent (the shared data folder beside the repo)")
    return SHARED_DATA


def required_backends() -> list[str]:
    return [n.strip() for n in os.environ.get("BBME_REQUIRE_BACKENDS", "").split(",") if n.strip()]


def skip_unless_required(extra: str, reason: str):
    """Skip with ``reason``, or fail where ``BBME_REQUIRE_EXTRAS`` (comma-separated, set by CI) names ``extra``."""
    required = {n.strip() for n in os.environ.get("BBME_REQUIRE_EXTRAS", "").split(",") if n.strip()}
    if extra in required:
        pytest.fail(f"{reason} (BBME_REQUIRE_EXTRAS requires {extra})")
    pytest.skip(reason)


def read_video(path) -> list[np.ndarray]:
    """Every frame of a written video, read back with OpenCV."""
    capture = cv2.VideoCapture(str(path))
    assert capture.isOpened(), f"{path} is not a readable video"
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    return frames
