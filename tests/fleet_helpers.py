"""Recordings written for the batch tests, and what the detector says about them in this process."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import cv2

import bbme
from bbme.records import frame_record
from bbme.synthetic import SyntheticClip

#: Fields of a JSON line that depend on the run (times), left out when comparing.
TIMED = ("time_s", "latency_s")


def clip(frames: int, *, seed: int, height: int = 120, width: int = 160) -> list:
    return list(SyntheticClip(frames, height=height, width=width, seed=seed))


def write_video(path: Path, frames, *, fps: float = 20.0) -> Path:
    """An MJPG .avi (lossy: compare with what is decoded back, :func:`decoded`)."""
    height, width = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (width, height))
    for frame in frames:
        writer.write(frame)
    writer.release()
    return path


def decoded(path: Path) -> list:
    """The frames of a written video as this process decodes them (:func:`conftest.read_video`)."""
    from conftest import read_video

    return read_video(path)


def write_images(folder: Path, frames) -> Path:
    folder.mkdir()
    for i, frame in enumerate(frames):
        cv2.imwrite(str(folder / f"{i:04d}.png"), frame)
    return folder


def write_truth_beside(video: Path, frames: int, *, box=(40, 30, 30, 60), speed: int = 2) -> Path:
    """``NAME.gt.txt`` beside ``video``: one walker moving right, MOTChallenge lines."""
    x, y, w, h = box
    lines = [f"{i + 1},1,{x + speed * i},{y},{w},{h},1,1,1" for i in range(frames)]
    path = video.with_suffix(".gt.txt")
    path.write_text("\n".join(lines) + "\n")
    return path


def expected_lines(frames, *, fps=None, **options) -> list[dict]:
    """The JSON lines ``bbme batch`` should write for ``frames``, times left out; stamps index / ``fps``."""
    detector = bbme.Detector(maps=False, fps=fps, **options)
    out = []
    for frame in frames:
        result = detector.process(frame)
        if result is not None:
            stamp_ns = None if not fps else int(round(result.frame_index * 1e9 / fps))
            out.append(without_times(frame_record(result, stamp_ns=stamp_ns)))
    return out


def without_times(record: dict) -> dict:
    return {k: v for k, v in record.items() if k not in TIMED}


def read_lines(path) -> list[dict]:
    return [without_times(json.loads(line)) for line in Path(path).read_text().splitlines() if line.strip()]


class KillOnce:
    """An ``on_event`` listener that SIGKILLs the worker of ``unit`` at its first progress report."""

    def __init__(self, recording_id: str):
        self.recording_id = recording_id
        self.killed: int | None = None
        self.events = []

    def __call__(self, event) -> None:
        self.events.append(event)
        if self.killed is None and event.kind == "frames" and event.unit.startswith(self.recording_id):
            self.killed = event.pid
            os.kill(event.pid, signal.SIGKILL)


def partials(folder: Path) -> list[Path]:
    return [p for p in folder.rglob(".*") if ".partial" in p.name]
