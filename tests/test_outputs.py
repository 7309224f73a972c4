"""No output destroys an input or looks complete before it is: the checks, and the command line run for real."""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time

import cv2
import pytest

from bbme.outputs import OutputError, check_outputs, partial_path, pattern_regex, publish
from bbme.synthetic import SyntheticClip
from bbme.video import VideoFileWriter

from conftest import read_video


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def bbme_command(*args, cwd=None, timeout=180) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bbme", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout)


def error_lines(run) -> list[str]:
    return [line for line in run.stderr.splitlines() if line.strip()]


@pytest.fixture()
def clip(tmp_path):
    path = tmp_path / "clip.avi"
    with VideoFileWriter(path, 10) as writer:
        for frame in SyntheticClip(8, height=96, width=128, seed=4):
            writer.write(frame)
    return path


# -- check_outputs ----------------------------------------------------------------


def test_same_file_by_path_link_or_inode(tmp_path, clip):
    os.symlink(clip, tmp_path / "link.avi")
    os.link(clip, tmp_path / "hard.avi")
    (tmp_path / "sub").mkdir()
    for output in (clip, tmp_path / "." / "clip.avi", tmp_path / "sub" / ".." / "clip.avi",
                   tmp_path / "link.avi", tmp_path / "hard.avi"):
        with pytest.raises(OutputError, match=r"--out .* is the input input \(the same file\)"):
            check_outputs({"input": clip}, {"--out": output})
    # The other way round too: the input named through a link, the output by its real name.
    with pytest.raises(OutputError, match="the same file"):
        check_outputs([tmp_path / "link.avi"], [clip])
    check_outputs([clip], [tmp_path / "other.avi", tmp_path / "sub" / "clip.avi"])


def test_a_folder_holding_an_input_and_pattern_names(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(3):
        (frames / f"{i:05d}.png").write_bytes(b"png")
    with pytest.raises(OutputError, match="--panels .*frames is a folder holding the input"):
        check_outputs({"input": frames / "00001.png"}, {"--panels": frames})
    with pytest.raises(OutputError, match="folder holding the input"):
        check_outputs({"input": frames}, {"--panels": tmp_path})  # the input folder itself, further up
    pattern = frames / "%05d.png"
    with pytest.raises(OutputError, match="is the input input \\(00002.png\\)"):
        check_outputs({"input": pattern}, {"--out": frames / "00002.png"})
    with pytest.raises(OutputError, match="a name the input pattern input reads"):
        check_outputs({"input": pattern}, {"--out": frames / "00007.png"})  # not there yet, but would be read
    check_outputs({"input": pattern}, {"--out": frames / "out.mp4", "--panels": tmp_path / "panels"})
    assert pattern_regex("frame_%06d.png").fullmatch("frame_000012.png") and pattern_regex("a.png") is None


def test_outputs_against_each_other_and_what_is_skipped(tmp_path):
    with pytest.raises(OutputError, match="--out and --json name the same path .*outputs need different paths"):
        check_outputs([], {"--out": tmp_path / "a", "--panels": None, "--json": tmp_path / "." / "a"})
    check_outputs([0, None, tmp_path / "missing.mp4"], [tmp_path / "missing.mp4"])  # cameras; nothing to lose
    with pytest.raises(TypeError, match="inputs must be an iterable or mapping of paths, got the single path"):
        check_outputs(str(tmp_path), [])
    with pytest.raises(TypeError, match="outputs must hold paths, got float"):
        check_outputs([], [1.5])


def test_partial_files_are_hidden_beside_the_output_and_published_whole(tmp_path):
    final = tmp_path / "result.jsonl"
    final.write_text("old\n")
    partial = partial_path(final)
    assert partial.parent == tmp_path and partial.name.startswith(".result.jsonl.") and partial.suffix == ".jsonl"
    assert partial != partial_path(final)  # unique
    partial.write_text("new\n")
    assert final.read_text() == "old\n"
    publish(partial, final)
    assert final.read_text() == "new\n" and not partial.exists()
    with pytest.raises(OutputError, match="cannot write .*missing"):
        partial_path(tmp_path / "missing" / "x.mp4")


# -- the command line -------------------------------------------------------------


@pytest.mark.parametrize("how", ["same path", "relative path", "symbolic link", "hard link"])
def test_detect_refuses_to_overwrite_its_input(tmp_path, clip, how):
    before = digest(clip)
    output = {"same path": clip, "relative path": "./clip.avi", "symbolic link": tmp_path / "l.avi",
              "hard link": tmp_path / "h.avi"}[how]
    if how == "symbolic link":
        os.symlink(clip, output)
    if how == "hard link":
        os.link(clip, output)
    for option in ("--out", "--panels", "--json"):
        run = bbme_command("detect", clip, option, output, "--backend", "numpy", cwd=tmp_path)
        assert run.returncode == 1, run.stderr
        (line,) = error_lines(run)
        assert line.startswith(f"bbme: {option} ") and "is the input" in line and "(the same file)" in line
        assert run.stdout == ""  # refused before anything was opened
    assert digest(clip) == before and len(read_video(clip)) == 8


def test_detect_refuses_the_input_folder_as_panels(tmp_path):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i, frame in enumerate(SyntheticClip(3, height=64, width=64)):
        cv2.imwrite(str(frames / f"frame_{i:06d}.png"), frame)
    before = {p.name: digest(p) for p in frames.iterdir()}
    for source in (frames, frames / "frame_%06d.png"):
        run = bbme_command("detect", source, "--panels", frames, "--backend", "numpy")
        (line,) = error_lines(run)
        assert run.returncode == 1 and ("is the input" in line or "holding the input" in line), line
    assert {p.name: digest(p) for p in frames.iterdir()} == before


def test_a_killed_run_leaves_the_earlier_output_and_a_hidden_partial(tmp_path):
    source = tmp_path / "long.avi"
    with VideoFileWriter(source, 20) as writer:
        for frame in SyntheticClip(300, height=96, width=128, seed=1):
            writer.write(frame)
    js = tmp_path / "f.jsonl"
    js.write_text('{"earlier": true}\n')
    proc = subprocess.Popen([sys.executable, "-m", "bbme", "detect", str(source), "--backend", "numpy",
                             "--json", str(js), "--out", str(tmp_path / "o.mp4")],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while True:
            partial = [p for p in tmp_path.iterdir() if p.name.startswith(".f.jsonl.")]
            if partial and len(partial[0].read_text().splitlines()) >= 3:
                break
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert js.read_text() == '{"earlier": true}\n' and not (tmp_path / "o.mp4").exists()
    assert all(line.startswith('{"frame":') for line in partial[0].read_text().splitlines())


def test_fps_that_cannot_work_and_an_impossible_block_size(clip):
    for fps in ("0", "-3", "nan", "inf"):
        run = bbme_command("detect", clip, "--fps", fps, "--out", clip.with_name("o.mp4"), "--backend", "numpy")
        assert run.returncode == 2
        (line,) = error_lines(run)
        assert line.startswith("bbme: --fps must be a positive number, got ")
        assert not clip.with_name("o.mp4").exists()
    run = bbme_command("detect", clip, "--block-size", "100", "--json", clip.with_name("f.jsonl"),
                       "--backend", "numpy")
    assert run.returncode == 1 and run.stdout == ""
    (line,) = error_lines(run)
    assert "at least one 100x100 block" in line
    assert not clip.with_name("f.jsonl").exists()
