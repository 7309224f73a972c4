"""The comparison engines built from OpenCV on the host: one name each, a probe that says what is missing."""

from __future__ import annotations

import pytest

from bbme.backends import BackendUnavailableError
from bbme.backends.dis import DISBackend
from bbme.backends.sad import OpenCVSADBackend
from bbme.backends.stereobm import StereoBMBackend

cv2 = pytest.importorskip("cv2")

ENGINES = [DISBackend, StereoBMBackend, OpenCVSADBackend]


@pytest.mark.parametrize("host_engine", ENGINES, ids=lambda e: e.family)
def test_each_is_one_host_device_named_by_its_family(host_engine):
    assert host_engine.probe() == ([host_engine.family], {})
    backend = host_engine.open(host_engine.family)
    assert backend.name == host_engine.family and backend.kind == "cpu" and backend.comparison
    assert backend.description.startswith(f"OpenCV {cv2.__version__} ") and "threads)" in backend.description
    family = host_engine.family
    with pytest.raises(ValueError, match=f"backend '{family}' takes no device, got '{family}:0'"):
        host_engine.open(f"{family}:0")


@pytest.mark.parametrize("host_engine", [e for e in ENGINES if e.needs], ids=lambda e: e.family)
def test_a_build_without_the_engine_is_unavailable_with_the_reason(host_engine, monkeypatch):
    monkeypatch.delattr(cv2, host_engine.needs[0])
    names, reasons = host_engine.probe()
    why = f"this OpenCV {cv2.__version__} build has no {host_engine.needs[1]}"
    assert names == [] and reasons == {host_engine.family: why}
    with pytest.raises(BackendUnavailableError, match="build has no"):
        host_engine.open(host_engine.family)
