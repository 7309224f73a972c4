"""``bbme batch`` and the local engine, for real: worker processes over generated recordings.

Every output is read back and compared with the detector run in this
process on the same frames; a worker is killed mid-recording and its
recording must come out the same after the retry.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import pytest

from bbme.backends import get_backend
from bbme.backends.fallback import DeviceFaultError
from bbme.evaluation import evaluate, load_sequence
from bbme.fleet import BatchError, plan_units, recording_id, run_batch
from bbme.fleet.inputs import discover
from bbme.fleet.runner import classify, process_unit
from bbme.outputs import OutputError

from fleet_helpers import (KillOnce, clip, decoded, expected_lines, partials, read_lines, write_images,
                           write_truth_beside, write_video)

#: Large enough for the generated walkers to be found (at 160x120 nothing is).
SIZE = {"height": 240, "width": 320}
SCORED = ("recall", "precision", "false_alarm_rate", "steering_agreement", "changes_per_s", "delay_frames_mean")


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp("fleet")
    walk = write_video(root / "walk.avi", clip(24, seed=1, **SIZE))
    write_truth_beside(walk, 24)
    images = write_images(root / "frames", clip(18, seed=2, **SIZE))
    other = write_video(root / "other.avi", clip(30, seed=3, **SIZE))
    listing = root / "fleet.txt"
    listing.write_text("# the day's drives\nwalk.avi\nframes   # a folder of PNGs\n\nother.avi\n")
    return {"root": root, "walk": walk, "images": images, "other": other, "listing": listing}


def _row(report, path):
    return next(r for r in report.rows if r["recording"] == recording_id(path))


def test_batch_writes_what_the_detector_says_and_a_rerun_skips_it(fleet, tmp_path):
    out = tmp_path / "out"
    report = run_batch([fleet["listing"]], out, backend="numpy", workers=2)
    ids = [recording_id(fleet[k]) for k in ("walk", "images", "other")]
    assert report.processed == ids and not report.failed and not report.skipped
    expected = {
        "walk": expected_lines(decoded(fleet["walk"]), fps=20.0, backend="numpy"),
        "images": expected_lines(clip(18, seed=2, **SIZE), backend="numpy"),
        "other": expected_lines(decoded(fleet["other"]), fps=20.0, backend="numpy"),
    }
    assert all(any(line["obstacles"] for line in lines) for lines in expected.values())
    for key, lines in expected.items():
        assert read_lines(out / "recordings" / f"{recording_id(fleet[key])}.jsonl") == lines, key
        assert _row(report, fleet[key])["results"] == len(lines)

    with open(out / "frames.csv", newline="") as table:
        rows = list(csv.DictReader(table))
    assert [(r["recording"], int(r["frame"])) for r in rows] == [
        (recording_id(fleet[k]), line["frame"]) for k in ("walk", "images", "other") for line in expected[k]]
    assert [r["decision"] for r in rows] == [line["decision"] for k in expected for line in expected[k]]
    with open(out / "summary.csv", newline="") as table:
        assert [(r["recording"], r["status"]) for r in csv.DictReader(table)] == [(i, "done") for i in ids]

    # Ground truth beside walk.avi: its metrics are those `bbme evaluate` gives.
    assert report.evaluation["recordings"] == [ids[0]]
    reference = evaluate({"default": {"backend": "numpy"}}, [load_sequence(fleet["walk"])], progress=False)
    metrics = _row(report, fleet["walk"])["evaluation"]["metrics"]
    for key in SCORED:
        assert metrics[key] == reference.runs[0].metrics[key], key
    assert _row(report, fleet["images"])["evaluation"] is None

    assert sorted(w["worker"] for w in report.workers) == ["numpy#0", "numpy#1"]
    assert sum(w["results"] for w in report.workers) == sum(len(v) for v in expected.values())
    assert all(w["fps"] > 0 for w in report.workers)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["processed"] == ids and summary["workers"] == report.workers
    assert not list((out / "units").iterdir()) and not partials(out)

    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "recordings").iterdir()}
    again = run_batch([fleet["listing"]], out, backend="numpy", workers=2)
    assert again.skipped == ids and again.processed == [] and not again.failed
    assert any(note.startswith("skipped 3 recording(s) complete") for note in again.notes)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "recordings").iterdir()} == stamps
    with open(out / "frames.csv", newline="") as table:
        assert len(list(csv.DictReader(table))) == len(rows)  # the tables still cover every recording
    assert again.evaluation["pooled"] == report.evaluation["pooled"]


def test_a_killed_worker_has_its_recording_retried_on_another(tmp_path):
    long = write_video(tmp_path / "long.avi", clip(400, seed=4))
    short = write_video(tmp_path / "short.avi", clip(20, seed=5))
    kill = KillOnce(recording_id(long))
    report = run_batch([long, short], tmp_path / "out", backend="numpy", workers=2, on_event=kill)
    assert kill.killed is not None
    assert report.processed == [recording_id(long), recording_id(short)] and not report.failed
    row = _row(report, long)
    assert row["attempts"] == 2
    assert len(row["retried_after"]) == 1 and "killed by SIGKILL" in row["retried_after"][0]
    killed_worker = next(e.worker for e in kill.events if e.pid == kill.killed)
    assert row["workers"] != [killed_worker]  # the retry went to the other worker
    assert any(e.kind == "died" and e.pid == kill.killed for e in kill.events)
    assert read_lines(tmp_path / "out" / "recordings" / f"{recording_id(long)}.jsonl") == \
        expected_lines(decoded(long), fps=20.0, backend="numpy")
    assert not partials(tmp_path / "out")


def test_split_recordings_join_with_one_frame_of_overlap(tmp_path):
    frames = clip(30, seed=6)
    folder = write_images(tmp_path / "seq", frames)
    report = run_batch([folder], tmp_path / "out", backend="numpy", workers=2, split_every=7, preset="paper")
    row = _row(report, folder)
    assert row["units"] == 5 and row["results"] == 29
    # Which worker took which segment depends on the machine's load; that all five ran, once each, does not.
    assert len(row["unit_rows"]) == 5
    lines = read_lines(tmp_path / "out" / "recordings" / f"{recording_id(folder)}.jsonl")
    assert [line["frame"] for line in lines] == list(range(1, 30))
    # The paper's rule judges each frame alone, so the cuts change nothing.
    assert lines == expected_lines(frames, backend="numpy", preset="paper")


def test_plan_cuts_at_stated_frames(fleet):
    (recording,), _, _ = discover([fleet["other"]])  # 30 frames: results for frames 1..29
    units = plan_units([recording], split_every=10)
    assert [(u.start, u.stop) for u in units] == [(0, 10), (10, 20), (20, None)]
    assert [u.expected_results for u in units] == [10, 10, 9]
    assert [(u.start, u.stop) for u in plan_units([recording], split_every=29)] == [(0, None)]
    with pytest.raises(ValueError, match="split_every"):
        plan_units([recording], split_every=0)


def test_cli_lists_failures_and_exits_1(fleet, tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"\x00not a video" * 100)
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "bbme", "batch", fleet["other"], bad, tmp_path / "missing.avi",
                           "--out-dir", out, "--backend", "numpy", "--workers", "1"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    failed = [line for line in done.stderr.splitlines() if line.startswith("bbme: failed: ")]
    assert len(failed) == 2 and "bad.mp4: cannot open video" in failed[0] and "missing.avi" in failed[1]
    assert "Traceback" not in done.stderr
    with open(out / "summary.csv", newline="") as table:
        statuses = [(r["status"], bool(r["reason"])) for r in csv.DictReader(table)]
    assert statuses == [("done", False), ("failed", True), ("failed", True)]
    assert "1 processed, 0 skipped (complete before), 2 failed" in done.stdout
    assert sorted(p.name for p in (out / "recordings").iterdir()) == [
        f"{recording_id(fleet['other'])}.json", f"{recording_id(fleet['other'])}.jsonl"]


def test_an_out_dir_holding_an_input_is_refused_before_any_work(fleet):
    with pytest.raises(OutputError, match="holding the input"):
        run_batch([fleet["other"]], fleet["root"], backend="numpy")
    assert not (fleet["root"] / "recordings").exists()


def test_a_folder_of_other_options_is_refused(tmp_path):
    run_batch([], tmp_path / "out", backend="numpy", preset="default")
    with pytest.raises(BatchError, match="preset: 'default' there, 'paper' here"):
        run_batch([], tmp_path / "out", backend="numpy", preset="paper")


@pytest.mark.parametrize("options, message", [
    ({"engine": "spark"}, "engine must be one of"),
    ({"retries": -1}, "retries"),
    ({"workers": 0}, "workers"),
    ({"split_every": 0}, "split_every"),
    ({"table": "xlsx"}, "table must be one of"),
    ({"block_size": 0}, "block_size"),
    ({"variant": "nope", "backend": "opencl"}, "variant must be one of"),
    ({"engine": "ray", "devices": ["numpy"]}, "devices applies to the local engine"),
])
def test_bad_options_fail_before_any_work(tmp_path, options, message):
    with pytest.raises((TypeError, ValueError), match=message):
        run_batch([tmp_path / "absent.avi"], tmp_path / "out", **options)
    assert not (tmp_path / "out").exists()


def test_a_device_fault_fails_the_unit_for_a_retry_and_leaves_nothing(fleet, tmp_path, monkeypatch):
    backend = get_backend("numpy")
    real = backend.open_stream

    def open_stream(*args, **kwargs):
        stream = real(*args, **kwargs)
        match, calls = stream.match, []

        def failing():
            calls.append(1)
            if len(calls) == 3:  # after the warm-up's match and one frame
                raise RuntimeError("injected launch failure")
            return match()

        stream.match = failing
        return stream

    monkeypatch.setattr(backend, "open_stream", open_stream)
    (unit,) = plan_units(discover([fleet["other"]])[0])
    (tmp_path / "units").mkdir()
    with pytest.raises(DeviceFaultError) as caught:
        process_unit(unit, options={}, backend="numpy", out_dir=tmp_path)
    failure = classify(caught.value)
    assert failure.retry and "injected launch failure" in str(failure)
    assert list((tmp_path / "units").iterdir()) == []  # no partial, nothing looking complete


def test_discovery_of_lists_folders_and_their_problems(fleet, tmp_path):
    mot = tmp_path / "MOT-01"
    write_images(_mkdir(mot) / "img1", clip(6, seed=9))
    (mot / "gt").mkdir()
    (mot / "gt" / "gt.txt").write_text("1,1,10,10,20,40,1,1,1\n2,1,12,10,20,40,1,1,1\n")
    (tmp_path / "empty").mkdir()
    inner = tmp_path / "inner.txt"
    inner.write_text(f"{fleet['walk']}\n")
    listing = tmp_path / "all.list"
    listing.write_text(f"MOT-01\n{fleet['other']}\n{fleet['other']}  # twice\nempty\ninner.txt\nnone.avi\n")
    recordings, problems, notes = discover([listing, fleet["images"]])
    assert [(r.kind, r.truth) for r in recordings] == [("mot", True), ("video", False), ("images", False)]
    assert recordings[0].frames == str(mot / "img1") and recordings[0].frame_count == 6
    assert recordings[1].frame_count == 30 and recordings[1].fps == 20.0
    assert notes == [f"{fleet['other']} is named more than once; it is processed once"]
    assert sorted(problems) == sorted([str(tmp_path / "empty"), str(inner), str(tmp_path / "none.avi")])
    assert "a list may not name another list" in problems[str(inner)]
    assert "not a recording" in problems[str(tmp_path / "empty")]


def _mkdir(path):
    path.mkdir()
    return path


def test_recording_ids_are_stable_and_never_shared(tmp_path):
    a, b = _mkdir(tmp_path / "robot1") / "drive.mp4", _mkdir(tmp_path / "robot2") / "drive.mp4"
    a.write_bytes(b"")
    b.write_bytes(b"")
    (tmp_path / "link.mp4").symlink_to(a)
    assert recording_id(a) != recording_id(b)
    assert recording_id(a).startswith("drive-") and recording_id(a) == recording_id(tmp_path / "link.mp4")


def test_a_bag_is_a_recording(tmp_path):
    try:
        import rosbags  # noqa: F401
    except ImportError:
        from conftest import skip_unless_required
        skip_unless_required("bags", "rosbags is not installed (pip install 'bbme[bags]')")
    from test_bags import write_ros2_bag
    frames = clip(8, seed=10)
    bag = write_ros2_bag(tmp_path / "drive", frames)
    report = run_batch([bag], tmp_path / "out", backend="numpy", workers=1)
    assert report.processed == [recording_id(bag)] and report.rows[0]["kind"] == "bag"
    lines = read_lines(tmp_path / "out" / "recordings" / f"{recording_id(bag)}.jsonl")
    assert [line["frame"] for line in lines] == list(range(1, 8))
    from test_bags import PERIOD
    fps = round(1e9 / PERIOD, 3)  # the frame rate of the bag's stamps sets the detector's time baseline
    assert [line["obstacles"] for line in lines] == [e["obstacles"] for e in expected_lines(frames, backend="numpy",
                                                                                             fps=fps)]
    assert all(line["stamp_ns"] is not None for line in lines)


def _jsonl_of(tmp_path, frames):
    from bbme.records import frame_record
    import bbme
    detector = bbme.Detector(backend="numpy", maps=False, fps=10.0)
    path = tmp_path / "r.jsonl"
    with open(path, "w") as out:
        for frame in frames:
            result = detector.process(frame)
            if result is not None:
                out.write(json.dumps(frame_record(result, stamp_ns=result.frame_index * 100_000_000, seconds=0.01))
                          + "\n")
    return path


def test_the_frames_table_in_csv_and_parquet(tmp_path):
    from bbme.fleet.tables import FRAME_COLUMNS, frame_row, write_frames_table
    lines = _jsonl_of(tmp_path, clip(40, seed=13, height=240, width=320))
    rows = [frame_row("r-1", json.loads(line)) for line in lines.read_text().splitlines()]
    assert any(r["obstacles"] for r in rows) and any(r["ttc_s"] is not None for r in rows)  # every column used
    assert write_frames_table(tmp_path / "frames.csv", [("r-1", lines)], table="csv") == len(rows)
    with open(tmp_path / "frames.csv", newline="") as table:
        read = list(csv.DictReader(table))
    assert tuple(read[0]) == FRAME_COLUMNS
    assert [(int(r["frame"]), r["decision"], r["x0"]) for r in read] == [
        (r["frame"], r["decision"], "" if r["x0"] is None else str(r["x0"])) for r in rows]
    try:
        import pyarrow.parquet as pq
    except ImportError:
        from conftest import skip_unless_required
        skip_unless_required("parquet", "pyarrow is not installed (pip install 'bbme[parquet]')")
    assert write_frames_table(tmp_path / "frames.parquet", [("r-1", lines)], table="parquet") == len(rows)
    assert pq.read_table(tmp_path / "frames.parquet").to_pylist() == rows


def test_parquet_without_pyarrow_says_what_to_install(monkeypatch):
    import builtins
    from bbme.fleet.tables import check_table_format
    real_import = builtins.__import__

    def no_arrow(name, *args, **kwargs):
        if name.startswith("pyarrow"):
            raise ImportError("No module named 'pyarrow'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_arrow)
    with pytest.raises(OutputError, match=r"pip install 'bbme\[parquet\]'"):
        check_table_format("parquet")


def test_ctrl_c_ends_the_workers_leaves_nothing_partial_and_a_rerun_completes(tmp_path):
    import os
    import signal
    import time
    paths = [write_video(tmp_path / f"drive{i}.avi", clip(200, seed=20 + i)) for i in range(2)]
    out = tmp_path / "out"
    command = subprocess.Popen([sys.executable, "-m", "bbme", "batch", *paths, "--out-dir", out, "--backend", "numpy",
                                "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while not partials(out / "units") and time.monotonic() < deadline and command.poll() is None:  # workers busy
        time.sleep(0.02)
    os.killpg(command.pid, signal.SIGINT)  # as Ctrl-C reaches the command and its workers
    stdout, stderr = command.communicate(timeout=120)
    assert command.returncode == 130, stderr
    assert "interrupted;" in stderr and "Traceback" not in stderr
    assert not partials(out) and not list((out / "units").iterdir())
    with open(out / "summary.csv", newline="") as table:
        assert {r["status"] for r in csv.DictReader(table)} <= {"done", "interrupted"}
    report = run_batch(paths, out, backend="numpy", workers=2)
    assert sorted(report.processed + report.skipped) == sorted(recording_id(p) for p in paths)
    assert not report.failed
