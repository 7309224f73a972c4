"""Sources that fail mid-run: the command ends as documented, and what was processed is kept.

A video truncated mid-stream is covered in test_cli.py
(``test_truncated_video_keeps_what_was_processed``); here: a zero-byte file,
a camera that stops delivering, and an unreadable image in a folder.
"""

from __future__ import annotations

import json

import cv2
import numpy as np

from bbme import video
from bbme.cli import main
from bbme.synthetic import SyntheticClip

from conftest import read_video

OPTIONS = ["--backend", "numpy", "--no-progress"]


def lines(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_zero_byte_file_is_refused_before_any_output(tmp_path, capsys):
    empty = tmp_path / "empty.mp4"
    empty.write_bytes(b"")
    assert main(["detect", str(empty), "--out", str(tmp_path / "o.mp4"), "--json", str(tmp_path / "f.jsonl"),
                 *OPTIONS]) == 1
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "cannot open video" in err[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.mp4"]


class StoppingCamera:
    """Stands in for cv2.VideoCapture(index): ``frames`` frames of a generated clip, then nothing."""

    def __init__(self, frames: int):
        self.clip = list(SyntheticClip(frames, height=96, width=128, seed=5))

    def isOpened(self):
        return True

    def get(self, prop):
        return 25.0 if prop == cv2.CAP_PROP_FPS else -1.0

    def read(self):
        return (True, self.clip.pop(0)) if self.clip else (False, None)

    def release(self):
        pass


def test_a_camera_that_stops_keeps_what_was_processed(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(video.cv2, "VideoCapture", lambda index: StoppingCamera(9))
    out, js = tmp_path / "o.avi", tmp_path / "f.jsonl"
    assert main(["detect", "0", "--out", str(out), "--json", str(js), *OPTIONS]) == 1
    monkeypatch.undo()  # cv2.VideoCapture itself was replaced; read_video needs the real one
    captured = capsys.readouterr()
    (line,) = captured.err.splitlines()
    assert "camera 0 stopped delivering frames after 9 frames" in line and "what was processed is written" in line
    assert [r["frame"] for r in lines(js)] == list(range(1, 9)) and len(read_video(out)) == 8
    assert "8 frames on numpy" in captured.out


def test_an_unreadable_image_in_a_folder_keeps_what_came_before(tmp_path, capsys):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i, frame in enumerate(SyntheticClip(6, height=64, width=96, seed=3)):
        cv2.imwrite(str(frames / f"{i:03d}.png"), frame)
    (frames / "003.png").write_bytes(np.random.default_rng(0).bytes(300))  # corrupt, mid-sequence
    js = tmp_path / "f.jsonl"
    assert main(["detect", str(frames), "--json", str(js), *OPTIONS]) == 1
    (line,) = capsys.readouterr().err.splitlines()
    assert "cannot read image" in line and "003.png" in line
    assert [r["frame"] for r in lines(js)] == [1, 2]
