"""Work over several devices: the assignment logic on fake device lists, and MultiDeviceBatch on CPU
backends standing in for GPUs (every exact backend gives the reference's results, so any mix must too)."""

from __future__ import annotations

import numpy as np
import pytest

import bbme
from bbme import devices as devices_module
from bbme.devices import Device, assign_streams, registry_devices, stream_devices, visible_gpus, worker_devices
from bbme.fleet.inputs import Recording
from bbme.fleet.schedule import Queue
from bbme.fleet.work import Unit
from bbme.synthetic import SyntheticClip

FOUR_GPUS = [Device("numpy", "cpu", "numpy"), *(Device(f"warp:cuda:{i}", "gpu", "warp") for i in range(4)),
             Device("warp:cpu", "cpu", "warp"), Device("opencl:0:0", "gpu", "opencl"),
             Device("opencl:0:1", "gpu", "opencl"), Device("opencl:1:0", "cpu", "opencl")]
CPU_ONLY = [Device("numpy", "cpu", "numpy"), Device("warp:cpu", "cpu", "warp"), Device("opencl:0:0", "cpu", "opencl")]


def test_every_visible_gpu_once_in_one_family():
    assert visible_gpus(available=FOUR_GPUS) == [f"warp:cuda:{i}" for i in range(4)]  # Warp sees them first
    assert visible_gpus("opencl", available=FOUR_GPUS) == ["opencl:0:0", "opencl:0:1"]
    assert visible_gpus(available=CPU_ONLY) == []
    # Only OpenCL sees a GPU (a Warp build without CUDA): that one.
    assert visible_gpus(available=[d for d in FOUR_GPUS if d.family != "warp"]) == ["opencl:0:0", "opencl:0:1"]


def test_one_worker_per_gpu_by_default_and_round_robin_beyond():
    assert worker_devices("auto", available=FOUR_GPUS) == ([f"warp:cuda:{i}" for i in range(4)], None)
    assert worker_devices("auto", workers=6, available=FOUR_GPUS)[0] == [
        "warp:cuda:0", "warp:cuda:1", "warp:cuda:2", "warp:cuda:3", "warp:cuda:0", "warp:cuda:1"]
    assert worker_devices("opencl", available=FOUR_GPUS)[0] == ["opencl:0:0", "opencl:0:1"]
    assert worker_devices("auto", devices=["warp:cuda:3", "warp:cuda:1"], available=FOUR_GPUS)[0] == [
        "warp:cuda:3", "warp:cuda:1"]
    with pytest.raises(ValueError, match="'warp:cuda:7' is not a device usable here"):
        worker_devices(devices=["warp:cuda:7"], available=FOUR_GPUS)
    with pytest.raises(ValueError, match="workers"):
        worker_devices(workers=0, available=FOUR_GPUS)


def test_without_a_gpu_one_worker_per_usable_core_says_why(monkeypatch):
    monkeypatch.setattr(devices_module, "usable_cores", lambda: 3)
    chosen, note = worker_devices("auto", available=CPU_ONLY)
    assert chosen == ["opencl:0:0"] * 3  # the fastest CPU backend (AUTO_PREFERENCE)
    assert "found no GPU" in note
    assert worker_devices("numpy", available=CPU_ONLY) == (["numpy"] * 3, None)
    # CPU backends named as devices: one worker each, the same code as for GPUs.
    assert worker_devices(devices=["numpy", "warp:cpu", "opencl:0:0"], available=CPU_ONLY)[0] == [
        "numpy", "warp:cpu", "opencl:0:0"]


def test_the_registry_list_has_no_alias_and_only_exact_backends():
    names = [d.name for d in registry_devices()]
    assert "opencl" not in names and "opencv-stereobm" not in names and "numpy" in names


def test_streams_shared_equally_or_by_load():
    assert assign_streams(10, ["a", "b", "c"]) == [4, 3, 3]
    assert assign_streams(2, ["a", "b", "c"]) == [1, 1, 0]
    assert assign_streams(10, ["a", "b"], weights=[3, 1]) == [8, 2]
    assert assign_streams(7, ["a", "b", "c"], weights=[1, 0, 1]) == [4, 0, 3]
    assert stream_devices(5, ["a", "b"]) == ["a", "a", "a", "b", "b"]
    for streams in range(1, 30):
        counts = assign_streams(streams, ["a", "b", "c", "d"])
        assert sum(counts) == streams and max(counts) - min(counts) <= 1
    with pytest.raises(ValueError, match="one number per device"):
        assign_streams(4, ["a", "b"], weights=[1])
    with pytest.raises(ValueError, match="must not all be 0"):
        assign_streams(4, ["a", "b"], weights=[0, 0])
    with pytest.raises(ValueError, match="streams"):
        assign_streams(0, ["a"])


def _units(n):
    recording = Recording(id="r", path="/r", frames="/r", kind="video", truth=False, frame_count=100)
    return [Unit(recording, start=10 * i, stop=10 * i + 10, index=i, count=n) for i in range(n)]


def test_a_failed_unit_goes_to_a_worker_that_has_not_tried_it_a_bounded_number_of_times():
    queue = Queue(_units(2), retries=1)
    first = queue.take("w0", others=True)
    assert queue.failed(first, "w0 died", retry=True)  # back in the queue, first in line
    assert queue.take("w0", others=True).id != first.id  # w0 tried it: it gets the other unit
    again = queue.take("w1", others=True)
    assert again.id == first.id
    assert not queue.failed(again, "w1 died", retry=True)  # retries spent: failed with both reasons
    assert queue.outcome.failed[first.id].reasons == ["w0 died", "w1 died"]
    assert queue.outcome.attempts[first.id] == 2


def test_a_failure_no_retry_mends_fails_at_once_and_a_lone_worker_retries_itself():
    queue = Queue(_units(2), retries=3)
    unit = queue.take("w0", others=False)
    assert not queue.failed(unit, "cannot open video", retry=False)
    other = queue.take("w0", others=False)
    queue.failed(other, "died", retry=True)
    assert queue.take("w0", others=False).id == other.id  # no other worker: the same one tries again


@pytest.fixture(scope="module")
def frames():
    clip = list(SyntheticClip(5, height=120, width=160, seed=8))
    # Five streams, each its own shifted view of the clip, so that every stream differs.
    return [np.stack([np.roll(f, 7 * s, axis=1) for s in range(5)]) for f in clip]


def _same(a: bbme.Result, b: bbme.Result) -> bool:
    return (a.frame_index == b.frame_index and a.threshold == b.threshold and a.obstacles == b.obstacles
            and np.array_equal(a.histogram, b.histogram) and a.steering == b.steering
            and [t.as_dict() for t in a.tracks] == [t.as_dict() for t in b.tracks])


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_streams_over_several_devices_give_what_one_device_gives(frames, preset):
    one = bbme.BatchDetector(streams=5, backend="numpy", preset=preset)
    with bbme.MultiDeviceBatch(streams=5, devices=["numpy", "opencl:0:0", "warp:cpu"], preset=preset) as many:
        assert many.devices == ["numpy", "numpy", "opencl:0:0", "opencl:0:0", "warp:cpu"]
        for batch in frames:
            expected, got = one.process(batch), many.process(batch)
            if expected is None:
                assert got is None
                continue
            assert [r.backend for r in got] == many.devices  # each result names its device
            assert all(_same(a, b) for a, b in zip(expected, got))


def test_on_one_device_it_is_one_batch_detector(frames):
    many = bbme.MultiDeviceBatch(streams=5, devices=["numpy"], preset="paper")
    one = bbme.BatchDetector(streams=5, backend="numpy", preset="paper")
    assert len(many.detectors) == 1 and many.detectors[0].streams == 5
    for batch in frames:
        expected, got = one.process(batch), many.process(batch)
        assert (expected is None and got is None) or all(_same(a, b) for a, b in zip(expected, got))


def test_more_devices_than_streams_leaves_some_idle():
    many = bbme.MultiDeviceBatch(streams=2, devices=["numpy", "warp:cpu", "opencl:0:0"])
    assert many.devices == ["numpy", "warp:cpu"] and len(many.detectors) == 2
    many.close()


@pytest.mark.parametrize("kwargs, error, message", [
    ({"streams": 2, "devices": "numpy"}, TypeError, "list of backend names"),
    ({"streams": 2, "devices": []}, ValueError, "non-empty"),
    ({"streams": 2, "devices": ["numpy", "numpy"]}, ValueError, "each device once"),
    ({"streams": 0, "devices": ["numpy"]}, ValueError, "streams"),
    ({"streams": 2, "devices": ["numpy"], "backend": "numpy"}, TypeError, "devices="),
])
def test_bad_arguments(kwargs, error, message):
    with pytest.raises(error, match=message):
        bbme.MultiDeviceBatch(**kwargs)


def test_frames_must_hold_every_stream():
    many = bbme.MultiDeviceBatch(streams=3, devices=["numpy", "warp:cpu"])
    with pytest.raises(ValueError, match=r"shape \(streams=3, H, W\)"):
        many.process(np.zeros((2, 120, 160), np.uint8))
    many.close()
