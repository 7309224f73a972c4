"""The Ray engine on a real local Ray cluster of two CPUs, a worker killed mid-recording included."""

from __future__ import annotations

import builtins

import pytest

from bbme.fleet import recording_id, run_batch
from bbme.fleet.ray_engine import RayUnavailableError, import_ray

from conftest import skip_unless_required
from fleet_helpers import KillOnce, clip, decoded, expected_lines, partials, read_lines, write_video


@pytest.fixture(scope="module")
def ray_cluster():
    try:
        import ray
    except ImportError:
        skip_unless_required("ray", "Ray is not installed (pip install 'bbme[ray]')")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="warning")
    yield ray
    ray.shutdown()


def test_actors_run_the_recordings_and_a_killed_one_is_retried(ray_cluster, tmp_path):
    long = write_video(tmp_path / "long.avi", clip(300, seed=11))
    short = write_video(tmp_path / "short.avi", clip(16, seed=12))
    kill = KillOnce(recording_id(long))
    out = tmp_path / "out"
    report = run_batch([long, short], out, engine="ray", backend="numpy", on_event=kill)
    assert kill.killed is not None
    assert report.processed == [recording_id(long), recording_id(short)] and not report.failed
    row = next(r for r in report.rows if r["recording"] == recording_id(long))
    assert row["attempts"] == 2 and "died" in row["retried_after"][0]
    assert any(e.kind == "died" for e in kill.events)
    for path in (long, short):
        assert read_lines(out / "recordings" / f"{recording_id(path)}.jsonl") == \
            expected_lines(decoded(path), fps=20.0, backend="numpy")
    # One actor per CPU slot of the two-CPU cluster, each naming its node and device.
    assert {w["worker"].split()[0] for w in report.workers} <= {"ray#0", "ray#1"}
    assert all(w["device"] == "numpy" for w in report.workers)
    assert not partials(out)
    assert ray_cluster.is_initialized()  # a cluster the run did not start is left running


def test_without_ray_the_error_says_what_to_install(monkeypatch, tmp_path):
    real_import = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError("No module named 'ray'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(RayUnavailableError, match=r"pip install 'bbme\[ray\]'"):
        import_ray()
    with pytest.raises(RayUnavailableError, match="needs Ray"):
        run_batch([tmp_path / "clip.avi"], tmp_path / "out", engine="ray")
    assert not (tmp_path / "out").exists()
