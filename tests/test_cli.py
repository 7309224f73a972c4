"""The ``bbme`` command run for real, in a subprocess, on generated and real clips.

Outputs are read back (videos with ``cv2.VideoCapture``, JSON line by line)
and checked against the detector run in this process on the same frames.
"""

from __future__ import annotations

import io
import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

import bbme
from bbme.commands import reporting
from bbme.commands.detect import Stats
from bbme.render import panel_shape
from bbme.synthetic import SyntheticClip
from bbme.video import VideoFileWriter

from conftest import read_video, skip_without_data

DECISIONS = {"straight", "left", "right", "stop"}


def bbme_command(*args, cwd=None, timeout=180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bbme", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def read_jsonl(path) -> list[dict]:
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got {lines}"
    assert lines[0].startswith("bbme: ") and "Traceback" not in stderr
    return lines[0]


def expected_records(frames, **detector_options) -> list[dict]:
    """What ``bbme detect --json`` should say about ``frames``, computed in this process.

    ``detector_options`` must name the frame rate the command gives the detector (``fps``): the
    input's, or the demo's.
    """
    det = bbme.Detector(maps=False, **detector_options)
    out = []
    for frame in frames:
        result = det.process(frame)
        if result is not None:
            out.append({"frame": result.frame_index, "threshold": result.threshold,
                        "obstacles": [o.as_dict() for o in result.obstacles],
                        "tracks": [t.as_dict() for t in result.tracks], **result.steering.as_dict()})
    return out


def check_records(records, expected):
    assert [r["frame"] for r in records] == list(range(1, len(expected) + 1))
    for got, want in zip(records, expected):
        assert got["time_s"] > 0
        assert {k: got[k] for k in want} == want


@pytest.fixture(scope="module")
def clip_frames():
    return list(SyntheticClip(16, height=240, width=320, seed=7))


@pytest.fixture(scope="module")
def clip_video(tmp_path_factory, clip_frames):
    path = tmp_path_factory.mktemp("clip") / "clip.mp4"
    with VideoFileWriter(path, 20) as writer:
        for frame in clip_frames:
            writer.write(frame)
    return path


@pytest.fixture(scope="module")
def clip_pngs(tmp_path_factory, clip_frames):
    folder = tmp_path_factory.mktemp("pngs")
    for i, frame in enumerate(clip_frames):
        cv2.imwrite(str(folder / f"{i:05d}.png"), frame)
    return folder


def shared(relative: str) -> Path:
    return skip_without_data(relative)


# -- demo --------------------------------------------------------------------


def test_demo_writes_video_panels_and_json(tmp_path):
    out_dir = tmp_path / "nested" / "demo"
    run = bbme_command("demo", "--out-dir", out_dir, "--frames", 10, "--backend", "numpy")
    assert run.returncode == 0, run.stderr
    for name in ("demo.mp4", "panels.mp4", "demo.jsonl"):
        assert str(out_dir / name) in run.stdout
    annotated = read_video(out_dir / "demo.mp4")
    panel_frames = read_video(out_dir / "panels.mp4")
    assert len(annotated) == len(panel_frames) == 9
    assert annotated[0].shape == (480, 640, 3)
    assert panel_frames[0].shape == panel_shape((480, 640, 3))
    records = read_jsonl(out_dir / "demo.jsonl")
    check_records(records, expected_records(SyntheticClip(10), backend="numpy", fps=25.0))


def test_demo_with_defaults_is_quick(tmp_path):
    """The README's first command: default backend and clip, default folder ./bbme-demo."""
    start = time.perf_counter()
    run = bbme_command("demo", cwd=tmp_path)
    elapsed = time.perf_counter() - start
    assert run.returncode == 0, run.stderr
    out_dir = tmp_path / "bbme-demo"
    records = read_jsonl(out_dir / "demo.jsonl")
    assert len(records) == len(read_video(out_dir / "demo.mp4")) == len(read_video(out_dir / "panels.mp4")) > 0
    assert {r["decision"] for r in records} <= DECISIONS
    assert elapsed < 60, f"bbme demo took {elapsed:.1f} s"


# -- detect ------------------------------------------------------------------


def test_detect_video_writes_every_output(tmp_path, clip_video):
    out, panels, js = tmp_path / "out.mp4", tmp_path / "panels", tmp_path / "frames.jsonl"
    run = bbme_command("detect", clip_video, "--backend", "numpy", "--out", out, "--panels", panels, "--json", js)
    assert run.returncode == 0, run.stderr
    assert run.stderr == ""  # no progress bar when stderr is not a terminal, no warnings
    assert "15 frames on numpy" in run.stdout and "mean" in run.stdout and "worst" in run.stdout

    annotated = read_video(out)
    assert len(annotated) == 15 and annotated[0].shape == (240, 320, 3)
    names = sorted(p.name for p in panels.iterdir())
    assert names == [f"frame_{i:06d}.png" for i in range(1, 16)]
    assert cv2.imread(str(panels / names[0])).shape == panel_shape((240, 320))
    # The command sees the decoded video, as this process does.
    check_records(read_jsonl(js), expected_records(read_video(clip_video), backend="numpy", fps=20.0))


@pytest.mark.parametrize("as_pattern", [False, True], ids=["folder", "printf-pattern"])
def test_detect_images_with_detector_options(tmp_path, clip_pngs, clip_frames, as_pattern):
    source = clip_pngs / "%05d.png" if as_pattern else clip_pngs
    js = tmp_path / "f.jsonl"
    options = {"block_size": 16, "search_range": 6, "scale": 1, "min_column_blocks": 2}
    run = bbme_command("detect", source, "--backend", "numpy", "--block-size", 16, "--search-range", 6,
                       "--scale", 1, "--min-column-blocks", 2, "--json", js, "--out", tmp_path / "o.avi")
    assert run.returncode == 0, run.stderr
    records = read_jsonl(js)
    assert all(0 <= r["threshold"] <= 6 for r in records)
    check_records(records, expected_records(clip_frames, backend="numpy", **options))
    assert len(read_video(tmp_path / "o.avi")) == 15


def test_max_frames_and_steering_options(tmp_path, clip_pngs, clip_frames):
    js = tmp_path / "f.jsonl"
    run = bbme_command("detect", clip_pngs, "--backend", "numpy", "--max-frames", 5, "--json", js,
                       "--path-width", 0.9, "--margin", 0.05)
    assert run.returncode == 0, run.stderr
    records = read_jsonl(js)
    assert [r["frame"] for r in records] == [1, 2, 3, 4]
    det = bbme.Detector(backend="numpy", path_width=0.9, margin=0.05)
    det.process(clip_frames[0])
    result = det.process(clip_frames[1])
    assert records[0]["decision"] == result.steering.decision.value
    assert records[0]["free"] == [list(i) for i in result.steering.free]


@pytest.mark.parametrize("relative, max_frames, frames, size", [
    ("davis2016/JPEGImages/480p/lucia/%05d.jpg", 12, 11, (480, 854)),
    ("intel_sample_videos/face-demographics-walking.gif", None, 34, (270, 480)),
    ("opencv_vtest/vtest.avi", 8, 7, (576, 768)),
    ("fastmcd_woman/woman.mp4", 10, 9, (288, 352)),
])
def test_detect_real_clips(tmp_path, relative, max_frames, frames, size):
    path = shared(relative)
    out, panels, js = tmp_path / "out.mp4", tmp_path / "panels.mp4", tmp_path / "f.jsonl"
    limit = ["--max-frames", max_frames] if max_frames else []
    run = bbme_command("detect", path, *limit, "--backend", "numpy", "--out", out, "--panels", panels, "--json", js)
    assert run.returncode == 0, run.stderr
    records = read_jsonl(js)
    assert [r["frame"] for r in records] == list(range(1, frames + 1))
    height, width = size
    for r in records:
        assert r["decision"] in DECISIONS
        for box in r["obstacles"]:
            assert 0 <= box["x0"] < box["x1"] <= width and 0 <= box["y0"] < box["y1"] <= height
        edges = [x for interval in r["free"] for x in interval]
        assert edges == sorted(edges) and all(0 <= x <= width for x in edges)
    annotated, panel_frames = read_video(out), read_video(panels)
    assert len(annotated) == len(panel_frames) == frames
    assert annotated[0].shape[:2] == size
    assert panel_frames[0].shape == panel_shape(size)


def test_lucia_walker_is_found_where_the_annotation_is(tmp_path):
    """On DAVIS 'lucia' the detector's boxes overlap the annotated walker in most frames."""
    pattern = shared("davis2016/JPEGImages/480p/lucia/%05d.jpg")
    masks = shared("davis2016/Annotations/480p/lucia")
    js = tmp_path / "f.jsonl"
    run = bbme_command("detect", pattern, "--backend", "numpy", "--max-frames", 20, "--json", js)
    assert run.returncode == 0, run.stderr
    hits = 0
    records = read_jsonl(js)
    for r in records:
        mask = cv2.imread(str(masks / f"{r['frame']:05d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        hits += any(mask[b["y0"]:b["y1"], b["x0"]:b["x1"]].any() for b in r["obstacles"])
    assert hits >= len(records) // 2, f"walker inside a box in only {hits} of {len(records)} frames"


# -- failures ----------------------------------------------------------------


@pytest.fixture
def bad_inputs(tmp_path):
    (tmp_path / "junk.mp4").write_bytes(np.random.default_rng(1).bytes(4000))
    (tmp_path / "a_file").write_text("x")
    tiny = tmp_path / "tiny"
    tiny.mkdir()
    for i in range(3):
        cv2.imwrite(str(tiny / f"{i}.png"), np.full((6, 8, 3), 40 * i, np.uint8))
    single = tmp_path / "single"
    single.mkdir()
    cv2.imwrite(str(single / "0.png"), np.zeros((64, 64, 3), np.uint8))
    return tmp_path


@pytest.mark.parametrize("args, status, words", [
    (["{d}/missing.mp4"], 1, "no such file"),
    (["{d}/junk.mp4"], 1, "cannot open video"),
    (["99"], 1, "cannot open camera 99"),
    (["{d}/tiny"], 1, "at least one 8x8 block"),
    (["{d}/single"], 1, "needs at least 2"),
    (["{clip}", "--out", "{d}/missing/out.mp4"], 1, "does not exist"),
    (["{clip}", "--out", "{d}/a_file/out.mp4"], 1, "is not a folder"),
    (["{clip}", "--json", "{d}/missing/f.jsonl"], 1, "does not exist"),
    (["{clip}", "--out", "{d}/out.txt"], 1, "unknown output type"),
    (["{clip}", "--out", "{d}/x.mp4", "--panels", "{d}/x.mp4"], 1, "different paths"),
    (["{clip}", "--block-size", "0"], 2, "--block-size must be >= 1"),
    (["{clip}", "--path-width", "1.5"], 2, "--path-width"),
    (["{clip}", "--max-frames", "1"], 2, "--max-frames"),
    (["{clip}", "--backend", "nonesuch"], 2, "--backend"),
    (["{clip}", "--preset", "default:holds=2"], 2, "--preset 'default:holds=2': 'holds' is not a preset"),
    (["{clip}", "--preset", "fastest"], 2, "--preset must be one of ['default', 'paper']"),
])
def test_failures_give_one_clear_line(bad_inputs, clip_video, args, status, words):
    args = [a.format(d=bad_inputs, clip=clip_video) for a in args]
    backend = [] if "--backend" in args else ["--backend", "numpy"]
    run = bbme_command("detect", *args, *backend)
    assert run.returncode == status, (run.stdout, run.stderr)
    assert words in one_error_line(run.stderr)


def test_truncated_video_keeps_what_was_processed(tmp_path, clip_frames):
    source = tmp_path / "cut.avi"  # AVI keeps its header (and frame count) at the start
    with VideoFileWriter(source, 20) as writer:
        for frame in clip_frames:
            writer.write(frame)
    data = source.read_bytes()
    source.write_bytes(data[: len(data) * 6 // 10])
    decoded = len(read_video(source))
    assert 2 <= decoded < len(clip_frames)

    out, panels, js = tmp_path / "out.mp4", tmp_path / "panels.mp4", tmp_path / "f.jsonl"
    run = bbme_command("detect", source, "--backend", "numpy", "--out", out, "--panels", panels, "--json", js)
    assert run.returncode == 1
    line = one_error_line(run.stderr)
    assert f"ended after {decoded} of the {len(clip_frames)} frames" in line and "truncated" in line
    assert len(read_jsonl(js)) == len(read_video(out)) == len(read_video(panels)) == decoded - 1


def test_truncated_mp4_is_reported_before_any_output(tmp_path, clip_video):
    source = tmp_path / "cut.mp4"
    data = clip_video.read_bytes()
    source.write_bytes(data[: len(data) // 2])  # loses the index OpenCV writes at the end
    run = bbme_command("detect", source, "--backend", "numpy", "--out", tmp_path / "o.mp4", "--json",
                       tmp_path / "f.jsonl")
    assert run.returncode == 1
    assert "cannot open video" in one_error_line(run.stderr)
    assert not (tmp_path / "o.mp4").exists() and not (tmp_path / "f.jsonl").exists()


def test_ctrl_c_stops_cleanly(tmp_path, clip_frames):
    source = tmp_path / "long.mp4"
    with VideoFileWriter(source, 20) as writer:
        for _ in range(25):  # 400 frames, far more than get processed before the interrupt
            for frame in clip_frames:
                writer.write(frame)
    out, panels, js = tmp_path / "out.mp4", tmp_path / "panels.mp4", tmp_path / "f.jsonl"
    # SIGINT may be ignored by whoever started the tests; the command must see it as a terminal would.
    proc = subprocess.Popen(
        [sys.executable, "-m", "bbme", "detect", str(source), "--backend", "numpy",
         "--out", str(out), "--panels", str(panels), "--json", str(js)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    def lines_so_far() -> int:
        # Until the run ends the JSON lines go to a hidden partial file beside f.jsonl.
        partial = [p for p in tmp_path.iterdir() if p.name.startswith(".f.jsonl.")]
        return len(partial[0].read_text().splitlines()) if partial else 0

    try:
        deadline = time.monotonic() + 60
        while lines_so_far() < 5:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no progress within 60 s"
            time.sleep(0.05)
        assert not js.exists() and not out.exists()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, stderr
    assert "interrupted after" in one_error_line(stderr)
    records = read_jsonl(js)
    assert 5 <= len(records) < 399
    assert [r["frame"] for r in records] == list(range(1, len(records) + 1))
    assert len(read_video(out)) == len(read_video(panels)) == len(records)
    assert f"{len(records)} frames on numpy" in stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.jsonl", "long.mp4", "out.mp4", "panels.mp4"]


# -- backends, progress --------------------------------------------------------


@pytest.mark.parametrize("name", ["backends", "devices"])
def test_backends_lists_what_runs_and_why_not(name):
    run = bbme_command(name)
    assert run.returncode == 0, run.stderr
    assert "Available here:" in run.stdout and "numpy" in run.stdout
    assert "backend='auto' uses:" in run.stdout
    for missing, reason in bbme.unavailable().items():
        assert missing in run.stdout and reason in run.stdout


def test_backends_json():
    run = bbme_command("backends", "--json")
    assert run.returncode == 0, run.stderr
    info = json.loads(run.stdout)
    names = [b["name"] for b in info["available"]]
    assert names == bbme.backends()
    assert info["auto"]["name"] in names
    assert all(isinstance(r, str) and r for r in info["unavailable"].values())
    numpy_entry = info["available"][names.index("numpy")]
    assert numpy_entry["variants"] == bbme.variants("numpy") and numpy_entry["exact"] is True


class FakeTerminal(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


@pytest.mark.parametrize("tty", [True, False])
def test_progress_bar_only_on_a_terminal(monkeypatch, tty):
    monkeypatch.setattr(reporting, "PROGRESS_DELAY_S", 0.0)
    stream = FakeTerminal(tty)
    bar = reporting.progress_bar(40, enabled=True, stream=stream)
    for _ in range(40):
        bar.update(1)
    bar.close()
    text = stream.getvalue()
    if tty:
        assert "40/40" in text and "frame/s" in text and text.endswith("\n")
    else:
        assert text == ""
    silent = FakeTerminal(True)
    bar = reporting.progress_bar(None, enabled=False, stream=silent)
    bar.update(5)
    bar.close()
    assert silent.getvalue() == ""


def test_progress_bar_waits_until_a_run_lasts():
    stream = FakeTerminal(True)
    bar = reporting.progress_bar(10, enabled=True, stream=stream)  # the real delay, 0.5 s
    for _ in range(10):
        bar.update(1)
    bar.close()
    assert stream.getvalue() == ""


def test_summary_statistics():
    stats = Stats([0.01, 0.02, 0.01])
    assert stats.frames == 3
    assert stats.mean_fps() == pytest.approx(3 / 0.04)
    assert stats.worst_fps() == pytest.approx(50.0)
