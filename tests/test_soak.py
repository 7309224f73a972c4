"""The soak script (bench/soak.py) in a short pass: it runs, it measures, and it catches a leak."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

import bbme

SCRIPT = Path(__file__).resolve().parents[1] / "bench" / "soak.py"


@pytest.fixture(scope="module")
def soak():
    spec = importlib.util.spec_from_file_location("bbme_soak", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    yield module
    del sys.modules[spec.name]


def test_a_short_soak_passes_and_writes_its_figures(soak, tmp_path):
    backends = ",".join(["numpy", *soak.kernel_backends()[:1]])
    out = tmp_path / "soak.json"
    assert soak.main(["--frames", "300", "--detectors", "10", "--size", "96x72", "--backends", backends,
                      "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    phases = report["phases"]
    assert [(p["backend"], p["phase"]) for p in phases] == [
        (b, phase) for b in backends.split(",") for phase in ("frames", "detectors")]
    assert all(p["rss_start"] > 0 and p["threads_start"] > 0 and not p["problems"] for p in phases)
    assert phases[0]["count"] == 300 and phases[1]["count"] == 10
    assert report["tolerances"]["rss"] == soak.RSS_TOLERANCE


def test_a_leak_is_caught(soak, monkeypatch):
    kept = []
    process = bbme.Detector.process

    def leaky(self, frame):
        kept.append(np.ones(2**18, np.uint8))  # 256 KiB a frame, never released: 100 MiB in all
        return process(self, frame)

    monkeypatch.setattr(bbme.Detector, "process", leaky)
    (frames, detectors) = soak.run(backends=["numpy"], frames=400, detectors=5, size=(96, 72), log=lambda line: None)
    assert frames.problems and "host resident memory grew by" in frames.problems[0]


def test_bad_arguments(soak):
    with pytest.raises(SystemExit):
        soak.main(["--frames", "0"])
    with pytest.raises(SystemExit):
        soak.main(["--backends", "nonesuch"])
