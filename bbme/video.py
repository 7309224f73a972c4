"""Output writers (videos, PNG folders, JSON lines); the frame sources, re-exported from :mod:`bbme.sources`.

Writers always leave a valid file behind: video frames go through
``cv2.VideoWriter`` and are finalised by :meth:`FrameWriter.close` (also on
errors and Ctrl-C, when used as a context manager), PNG frames are written
whole and then renamed into place, and JSON lines are flushed one by one.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import cv2
import numpy as np

from .sources import (IMAGE_SUFFIXES, CameraSource, FrameSource, ImageFolderSource, ImagePatternSource,
                      InputError, IterableSource, TruncatedInputError, VideoFileSource, open_source, quiet_opencv)
from .sources.files import _premature_end  # noqa: F401  (kept importable from here)

__all__ = [
    "InputError", "TruncatedInputError", "OutputError",
    "FrameSource", "VideoFileSource", "ImagePatternSource", "ImageFolderSource", "CameraSource",
    "IterableSource", "open_source",
    "FrameWriter", "VideoFileWriter", "PngFolderWriter", "JsonLinesWriter", "open_writer",
    "check_output_path", "quiet_opencv", "VIDEO_SUFFIXES", "IMAGE_SUFFIXES",
]

#: Output suffixes written as video, with their fourcc.
VIDEO_SUFFIXES = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG", ".mkv": "mp4v"}


class OutputError(RuntimeError):
    """An output path cannot be written."""


# -- writers ---------------------------------------------------------------


def _output_kind(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix in VIDEO_SUFFIXES:
        return "video"
    if suffix == "" or path.is_dir():
        return "png-folder"
    raise OutputError(
        f"cannot write {path}: unknown output type {suffix!r}; use a video ({', '.join(VIDEO_SUFFIXES)}) "
        f"or a folder for PNG frames"
    )


def check_output_path(path: str | os.PathLike) -> Path:
    """Check, before any work, that ``path`` can be written as a video or a PNG folder.

    Parent folders are not created: a missing one is more likely a typo.

    Raises
    ------
    OutputError
        Naming the path and the problem.
    """
    path = Path(path)
    kind = _output_kind(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.exists():
        raise OutputError(f"cannot write {path}: folder {parent} does not exist")
    if not parent.is_dir():
        raise OutputError(f"cannot write {path}: {parent} is not a folder")
    if kind == "video" and path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder")
    if kind == "png-folder" and path.exists() and not path.is_dir():
        raise OutputError(f"cannot write PNG frames into {path}: it is a file, not a folder")
    target = path if path.exists() else parent
    if not os.access(target, os.W_OK):
        raise OutputError(f"cannot write {path}: permission denied")
    return path


class FrameWriter:
    """Writes a sequence of BGR frames of one size; use as a context manager."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.frames_written = 0
        self._size: tuple[int, int] | None = None

    def _check(self, frame: np.ndarray) -> np.ndarray:
        if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise TypeError(f"frame must be an (H, W, 3) uint8 array, got "
                            f"{getattr(frame, 'dtype', type(frame).__name__)} {getattr(frame, 'shape', '')}")
        size = (frame.shape[1], frame.shape[0])
        if self._size is None:
            self._size = size
        elif size != self._size:
            raise ValueError(f"frame must keep the size {self._size[0]}x{self._size[1]} of {self.path}, "
                             f"got {size[0]}x{size[1]}")
        return np.ascontiguousarray(frame)

    def write(self, frame: np.ndarray, index: int | None = None) -> None:
        """Append ``frame`` (H, W, 3) uint8; ``index`` is the input frame's number, where the
        output names frames by it (PNG folders), else ignored."""
        raise NotImplementedError

    def close(self) -> None:
        """Finalise the output; safe to call more than once."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class VideoFileWriter(FrameWriter):
    """A video file through ``cv2.VideoWriter`` (mp4v for .mp4/.mov/.mkv, MJPG for .avi).

    The file is opened with the first frame (which fixes the size); until
    :meth:`close` runs the container is incomplete.
    """

    def __init__(self, path: str | os.PathLike, fps: float):
        super().__init__(path)
        if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        self.fps = float(fps)
        self._writer: cv2.VideoWriter | None = None

    def write(self, frame: np.ndarray, index: int | None = None) -> None:
        frame = self._check(frame)
        if self._writer is None:
            fourcc = cv2.VideoWriter_fourcc(*VIDEO_SUFFIXES.get(self.path.suffix.lower(), "mp4v"))
            writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, self._size)
            if not writer.isOpened():
                writer.release()
                raise OutputError(f"cannot write video {self.path}: OpenCV could not open it for writing")
            self._writer = writer
        self._writer.write(frame)
        self.frames_written += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None


class PngFolderWriter(FrameWriter):
    """One PNG per frame, ``frame_000001.png`` ... (numbered by input frame), in a folder.

    Each file is encoded in full, written under a temporary name and renamed,
    so an interrupted run never leaves a partial PNG. Files of that naming
    left in the folder by an earlier run are removed when the first frame is
    written, as a video file would be overwritten.
    """

    NAME = re.compile(r"frame_\d{6,}\.png")

    def __init__(self, path: str | os.PathLike):
        super().__init__(path)
        self._started = False

    def write(self, frame: np.ndarray, index: int | None = None) -> None:
        frame = self._check(frame)
        if not self._started:
            try:
                self.path.mkdir(exist_ok=True)
                for old in self.path.iterdir():
                    if self.NAME.fullmatch(old.name):
                        old.unlink()
            except OSError as exc:
                raise OutputError(f"cannot write PNG frames into {self.path}: {exc.strerror or exc}") from None
            self._started = True
        index = self.frames_written if index is None else index
        ok, data = cv2.imencode(".png", frame)
        if not ok:
            raise OutputError(f"cannot encode frame {index} as PNG")
        final = self.path / f"frame_{index:06d}.png"
        partial = self.path / f".frame_{index:06d}.png.part"
        try:
            partial.write_bytes(data.tobytes())
            os.replace(partial, final)
        except OSError as exc:
            raise OutputError(f"cannot write {final}: {exc.strerror or exc}") from None
        self.frames_written += 1


def open_writer(path: str | os.PathLike, fps: float) -> FrameWriter:
    """A :class:`VideoFileWriter` for a video suffix, else a :class:`PngFolderWriter`."""
    path = Path(path)
    return VideoFileWriter(path, fps) if _output_kind(path) == "video" else PngFolderWriter(path)


class JsonLinesWriter:
    """One JSON object per line, each flushed whole, so the file stays valid when a run stops."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.lines_written = 0
        try:
            self._file = open(self.path, "w", encoding="utf-8")
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None

    def write(self, record: dict) -> None:
        line = json.dumps(record, separators=(",", ":")) + "\n"
        try:
            self._file.write(line)
            self._file.flush()
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {exc.strerror or exc}") from None
        self.lines_written += 1

    def close(self) -> None:
        if not self._file.closed:
            self._file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
