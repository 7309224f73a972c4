"""The test run says what it did not test: skip reasons are summarised, and CI's requirements turn them into failures."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REAL_CLIPS = "tests/test_video.py::test_real_clips_are_read_whole"


def pytest_run(*args, **env) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if not k.startswith("BBME_")}
    environment.update(env)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args], cwd=ROOT,
                          capture_output=True, text=True, env=environment, timeout=300)


def test_missing_data_is_summarised_then_required(tmp_path):
    absent = tmp_path / "no-data-here"
    run = pytest_run(REAL_CLIPS, BBME_SHARED_DATA=str(absent))
    assert run.returncode == 0, run.stdout
    assert "skipped: 3 tests, 1 reasons" in run.stdout
    assert f"    3  real clips not available: {absent} is absent" in run.stdout
    run = pytest_run(REAL_CLIPS, BBME_SHARED_DATA=str(absent), BBME_REQUIRE_DATA="1")
    assert run.returncode == 1 and "3 failed" in run.stdout
    assert "and BBME_REQUIRE_DATA is set" in run.stdout


def test_a_required_backend_that_cannot_run_fails():
    test = "tests/test_conformance.py::test_required_backends_are_available"
    assert pytest_run(test, BBME_REQUIRE_BACKENDS="numpy").returncode == 0
    run = pytest_run(test, BBME_REQUIRE_BACKENDS="numpy,warp:cuda:7")
    assert run.returncode == 1 and "warp:cuda:7" in run.stdout
