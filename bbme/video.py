"""Output writers (videos, PNG folders, JSON lines); the frame sources, re-exported from :mod:`bbme.sources`.

Writers never leave a half-written file under an output's name: each
writes under a hidden temporary name beside it (:func:`bbme.outputs.partial_path`)
and :meth:`FrameWriter.close` (also on errors and Ctrl-C, when used as a
context manager) moves the finished file into place, replacing an earlier
one only then (:func:`bbme.outputs.publish`). A writer that wrote nothing
publishes nothing and leaves an earlier file as it was. JSON lines are
flushed one by one, so the temporary file of a killed run holds every line
written before.
"""

from __future__ import annotations

import json
import os
import re
import secrets
from pathlib import Path

import cv2
import numpy as np

from .outputs import OutputError, discard, partial_path, publish, sync
from .sources import (IMAGE_SUFFIXES, CameraSource, FrameSource, ImageFolderSource, ImagePatternSource,
                      InputError, IterableSource, TruncatedInputError, VideoFileSource, open_source, quiet_opencv)

__all__ = [
    "InputError", "TruncatedInputError", "OutputError",
    "FrameSource", "VideoFileSource", "ImagePatternSource", "ImageFolderSource", "CameraSource",
    "IterableSource", "open_source",
    "FrameWriter", "VideoFileWriter", "PngFolderWriter", "JsonLinesWriter", "open_writer",
    "check_output_path", "quiet_opencv", "VIDEO_SUFFIXES", "IMAGE_SUFFIXES",
]

#: Output suffixes written as video, with their fourcc.
VIDEO_SUFFIXES = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG", ".mkv": "mp4v"}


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
    # Written beside it under a temporary name, then renamed: the folder must take new files
    # (a PNG folder that exists takes them itself).
    target = path if kind == "png-folder" and path.is_dir() else parent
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

    The video is written, from the first frame on (which fixes the size),
    under a temporary name beside ``path``; :meth:`close` finishes the
    container and moves it onto ``path``.
    """

    def __init__(self, path: str | os.PathLike, fps: float):
        super().__init__(path)
        if not (isinstance(fps, (int, float)) and np.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        self.fps = float(fps)
        self._writer: cv2.VideoWriter | None = None
        self._partial: Path | None = None

    def write(self, frame: np.ndarray, index: int | None = None) -> None:
        frame = self._check(frame)
        if self._writer is None:
            fourcc = cv2.VideoWriter_fourcc(*VIDEO_SUFFIXES.get(self.path.suffix.lower(), "mp4v"))
            self._partial = partial_path(self.path)
            writer = cv2.VideoWriter(str(self._partial), fourcc, self.fps, self._size)
            if not writer.isOpened():
                writer.release()
                discard(self._partial)
                self._partial = None
                raise OutputError(f"cannot write video {self.path}: OpenCV could not open it for writing")
            self._writer = writer
        self._writer.write(frame)
        self.frames_written += 1

    def close(self) -> None:
        if self._writer is not None:
            self._writer.release()
            self._writer = None
            partial, self._partial = self._partial, None
            publish(partial, self.path)


class PngFolderWriter(FrameWriter):
    """One PNG per frame, ``frame_000001.png`` ... (numbered by input frame), in a folder.

    Frames are written into a hidden staging folder (inside ``path`` when it
    exists, beside it otherwise); :meth:`close` moves them into ``path`` (a
    new folder is renamed into place whole) and only then removes the files
    of that naming an earlier run left there, as a video file would be
    replaced. Other files in the folder are never touched.
    """

    NAME = re.compile(r"frame_\d{6,}\.png")

    def __init__(self, path: str | os.PathLike):
        super().__init__(path)
        self._staging: Path | None = None
        self._written: set[str] = set()

    def _stage(self) -> Path:
        try:
            if self.path.is_dir():
                staging = self.path / f".bbme-{secrets.token_hex(4)}.partial"
            else:
                staging = partial_path(self.path)
                staging.unlink()  # reserved the name; a folder takes it
            staging.mkdir()
        except OSError as exc:
            raise OutputError(f"cannot write PNG frames into {self.path}: {exc.strerror or exc}") from None
        return staging

    def write(self, frame: np.ndarray, index: int | None = None) -> None:
        frame = self._check(frame)
        if self._staging is None:
            self._staging = self._stage()
        index = self.frames_written if index is None else index
        ok, data = cv2.imencode(".png", frame)
        if not ok:
            raise OutputError(f"cannot encode frame {index} as PNG")
        name = f"frame_{index:06d}.png"
        try:
            (self._staging / name).write_bytes(data.tobytes())
        except OSError as exc:
            raise OutputError(f"cannot write {self.path / name}: {exc.strerror or exc}") from None
        self._written.add(name)
        self.frames_written += 1

    def close(self) -> None:
        staging, self._staging = self._staging, None
        if staging is None:
            return
        try:
            if not self.path.exists():
                os.replace(staging, self.path)  # a new folder: in place at once, whole
                return
            for name in sorted(self._written):
                publish(staging / name, self.path / name, sync_folder=False)
            sync(self.path)
            for old in self.path.iterdir():
                if self.NAME.fullmatch(old.name) and old.name not in self._written:
                    old.unlink()
            discard(staging)
        except OSError as exc:
            raise OutputError(f"cannot write PNG frames into {self.path}: {exc.strerror or exc}") from None


def open_writer(path: str | os.PathLike, fps: float) -> FrameWriter:
    """A :class:`VideoFileWriter` for a video suffix, else a :class:`PngFolderWriter`."""
    path = Path(path)
    return VideoFileWriter(path, fps) if _output_kind(path) == "video" else PngFolderWriter(path)


class JsonLinesWriter:
    """One JSON object per line, each flushed whole, under a temporary name until :meth:`close`.

    :meth:`close` moves the file onto ``path`` if a line was written (an
    earlier file there is replaced then, not before).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.lines_written = 0
        self._partial = partial_path(self.path)
        try:
            self._file = open(self._partial, "w", encoding="utf-8")
        except OSError as exc:
            discard(self._partial)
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
        """Publish the lines if any was written, else leave ``path`` as it was."""
        if self.lines_written:
            self.commit()
        else:
            self.abort()

    def commit(self) -> Path:
        """Publish the file, empty or not, onto ``path``."""
        if not self._file.closed:
            self._file.close()
        return publish(self._partial, self.path)

    def abort(self) -> None:
        """Drop what was written; ``path`` stays as it was."""
        if not self._file.closed:
            self._file.close()
        discard(self._partial)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
