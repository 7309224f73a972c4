"""Shared fixtures: every exact backend x kernel variant usable here, and the shared data folder.

Nothing is skipped silently:

* ``BBME_REQUIRE_BACKENDS`` (comma-separated backend names, set by CI) turns a
  backend that cannot run into a failure instead of a smaller test matrix;
* ``BBME_REQUIRE_DATA=1`` (set by CI) turns a test that needs the shared
  data folder (real clips; ``BBME_SHARED_DATA`` may name another place for
  it) and cannot find it into a failure instead of a skip;
* at the end of every run, the reasons for the skipped tests are listed, each
  with its count.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest

import bbme
from bbme.backends import get_backend

#: The real clips: ``../shared/data`` beside the repository, or the folder ``BBME_SHARED_DATA`` names.
SHARED_DATA = Path(os.environ.get("BBME_SHARED_DATA") or Path(__file__).resolve().parents[1].parent / "shared" / "data")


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


def data_required() -> bool:
    return os.environ.get("BBME_REQUIRE_DATA", "") not in ("", "0")


def skip_without_data(relative: str | None = None) -> Path:
    """``SHARED_DATA`` (or the file ``relative`` in it); skips the test when absent, fails under BBME_REQUIRE_DATA."""
    if not SHARED_DATA.is_dir():
        reason = f"real clips not available: {SHARED_DATA} is absent (the shared data folder beside the repo)"
    elif relative is not None and not (SHARED_DATA / relative.split("%")[0]).exists():
        reason = f"real clips not available: {relative} is absent from {SHARED_DATA}"
    else:
        return SHARED_DATA if relative is None else SHARED_DATA / relative
    if data_required():
        pytest.fail(f"{reason}, and BBME_REQUIRE_DATA is set", pytrace=False)
    pytest.skip(reason)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    return skip_without_data()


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


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """List why tests were skipped, with counts, so that a smaller run than expected is seen."""
    reasons = Counter()
    for report in terminalreporter.stats.get("skipped", []):
        longrepr = report.longrepr
        reason = longrepr[2] if isinstance(longrepr, tuple) and len(longrepr) == 3 else str(longrepr)
        reasons[reason.removeprefix("Skipped: ")] += 1
    if not reasons:
        return
    terminalreporter.section(f"skipped: {sum(reasons.values())} tests, {len(reasons)} reasons")
    for reason, count in reasons.most_common():
        terminalreporter.write_line(f"{count:5d}  {reason}")
