"""Everyday command-line fit of ``bbme detect``: JSON on standard output, the end summary, --quiet,
short options, latency, help that points at files an installation has, and --realtime pacing."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import bbme
from bbme.sources.pacing import paced
from bbme.synthetic import SyntheticClip
from bbme.video import VideoFileWriter

from conftest import read_video


def bbme_command(*args, timeout=180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bbme", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    path = tmp_path_factory.mktemp("fit") / "clip.mp4"
    with VideoFileWriter(path, 20) as writer:
        for frame in SyntheticClip(16, height=240, width=320, seed=7):
            writer.write(frame)
    return path


def expected(frames) -> list[dict]:
    det = bbme.Detector(backend="numpy", maps=False, fps=20.0)  # the clip's frame rate, which detect passes on
    out = []
    for frame in frames:
        result = det.process(frame)
        if result is not None:
            out.append({"frame": result.frame_index, "obstacles": [o.as_dict() for o in result.obstacles],
                        **result.steering.as_dict()})
    return out


def test_json_to_stdout_and_everything_else_to_stderr(clip):
    run = bbme_command("detect", clip, "--backend", "numpy", "-j", "-")
    assert run.returncode == 0, run.stderr
    records = [json.loads(line) for line in run.stdout.splitlines()]  # nothing but JSON lines
    want = expected(read_video(clip))
    assert [{k: r[k] for k in want[0]} for r in records] == want
    for r in records:
        assert r["stamp_ns"] == r["frame"] * 50_000_000 and r["stamp_s"] == pytest.approx(r["frame"] / 20)
        assert 0 < r["time_s"] <= r["latency_s"] < 5
    assert "15 frames on numpy" in run.stderr
    assert re.search(r"latency p50 \d+\.\d ms, p99 \d+\.\d ms", run.stderr)


def test_summary_counts_obstacles_and_decisions_without_output_files(clip):
    run = bbme_command("detect", clip, "--backend", "numpy")
    assert run.returncode == 0, run.stderr
    want = expected(read_video(clip))
    counts = [len(r["obstacles"]) for r in want]
    decisions = {d: sum(r["decision"] == d for r in want) for d in ("straight", "left", "right", "stop")}
    line = next(line for line in run.stdout.splitlines() if "obstacles per frame" in line)
    assert f"mean {sum(counts) / len(counts):.2f}, max {max(counts)}" in line
    assert f"({sum(1 for n in counts if n)} of 15 frames with any)" in line
    assert "decisions: " + ", ".join(f"{d} {n}" for d, n in decisions.items()) in line


def test_quiet_and_short_options(tmp_path, clip):
    out, js = tmp_path / "o.mp4", tmp_path / "f.jsonl"
    run = bbme_command("detect", clip, "--backend", "numpy", "-q", "-o", out, "-j", js)
    assert run.returncode == 0, run.stderr
    assert run.stdout == "" and run.stderr == ""
    assert len(read_video(out)) == 15 and len(js.read_text().splitlines()) == 15
    loud = bbme_command("detect", clip, "--backend", "numpy", "-o", tmp_path / "p.mp4")
    assert "obstacles per frame" not in loud.stdout  # an output file was asked for
    assert "wrote" in loud.stdout and "latency p50" in loud.stdout


def test_a_reader_that_stops_early_ends_the_run_cleanly(clip):
    proc = subprocess.Popen([sys.executable, "-m", "bbme", "detect", str(clip), "--backend", "numpy", "-j", "-"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()
    proc.stdout.close()  # as `| head -1` does
    stderr = proc.stderr.read()
    assert proc.wait(timeout=60) == 0, stderr
    assert json.loads(first)["frame"] == 1
    assert "Traceback" not in stderr and "Exception ignored" not in stderr
    if "standard output closed" in stderr:  # the pipe buffer may have taken every line before it closed
        assert re.search(r"standard output closed after \d+ lines; stopped", stderr)


def test_help_names_documents_that_exist():
    run = bbme_command("detect", "--help")
    assert run.returncode == 0
    text = " ".join(run.stdout.split())
    named = re.findall(r"the rule: (\S+?\.md)", text)
    assert named and all(Path(p).is_file() for p in named), named
    assert "docs/" not in text.replace(named[0], "")


def test_paced_keeps_the_recorded_pace_and_never_drops():
    now = [100.0]
    slept = []

    def sleep(seconds):
        slept.append(round(seconds, 6))
        now[0] += seconds

    stamps = [0, 100_000_000, 200_000_000, None, 400_000_000]
    missing = []
    got = list(paced([(i, s) for i, s in enumerate(stamps)], on_missing=lambda: missing.append(1),
                     clock=lambda: now[0], sleep=sleep))
    assert [g[0] for g in got] == [0, 1, 2, 3, 4]
    assert slept == [0.1, 0.1, 0.2] and missing == [1]


def test_realtime_delivers_a_clip_at_its_frame_rate(tmp_path):
    path = tmp_path / "slow.avi"
    with VideoFileWriter(path, 10) as writer:  # 10 fps: 8 frames take 0.7 s
        for frame in SyntheticClip(8, height=96, width=128, seed=1):
            writer.write(frame)
    run = bbme_command("detect", path, "--backend", "numpy", "--realtime", "-j", "-")
    assert run.returncode == 0, run.stderr
    elapsed = float(re.search(r"; (\d+\.\d) s in all", run.stderr).group(1))
    assert 0.6 <= elapsed < 10
    assert len(run.stdout.splitlines()) == 7
