"""Frame sources (video files, image folders and patterns, cameras) and output writers.

Sources are iterables of (H, W, 3) BGR uint8 frames that fail loudly: a file
that cannot be opened, a video that ends before the frame count its header
announces, a camera that stops delivering, or a frame whose size differs
from the first each raise :class:`InputError` with one line saying so.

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
from typing import Iterable, Iterator

import cv2
import numpy as np

from .outputs import OutputError, discard, partial_path, publish, sync

__all__ = [
    "InputError", "TruncatedInputError", "OutputError",
    "FrameSource", "VideoFileSource", "ImagePatternSource", "ImageFolderSource", "CameraSource",
    "IterableSource", "open_source",
    "FrameWriter", "VideoFileWriter", "PngFolderWriter", "JsonLinesWriter", "open_writer",
    "check_output_path", "quiet_opencv", "VIDEO_SUFFIXES", "IMAGE_SUFFIXES",
]

#: Output suffixes written as video, with their fourcc.
VIDEO_SUFFIXES = {".mp4": "mp4v", ".m4v": "mp4v", ".mov": "mp4v", ".avi": "MJPG", ".mkv": "mp4v"}
#: Image suffixes an input folder is scanned for.
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm", ".pbm", ".jp2"}


class InputError(RuntimeError):
    """An input cannot be opened, cannot be decoded or stops delivering frames."""


class TruncatedInputError(InputError):
    """A video or image sequence ended before the frame count its header announced."""


def quiet_opencv() -> None:
    """Silence OpenCV's and FFmpeg's own console messages; the sources report problems themselves.

    FFmpeg's level is read once, when OpenCV first opens a video, so this
    must run before that; a level the user set in ``OPENCV_FFMPEG_LOGLEVEL``
    is kept.
    """
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")  # AV_LOG_QUIET
    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    except AttributeError:  # builds without the logging module
        pass


# -- sources ---------------------------------------------------------------


class FrameSource:
    """An iterable of (H, W, 3) BGR uint8 frames, all of one size.

    Attributes
    ----------
    name : str
        How messages refer to the source.
    fps : float or None
        Frame rate the source declares, if any.
    frame_count : int or None
        Frames the source announces, if known (not for cameras).
    frames_read : int
        Frames delivered so far.
    """

    name: str = "input"
    fps: float | None = None
    frame_count: int | None = None

    def __init__(self) -> None:
        self.frames_read = 0
        self._shape: tuple[int, ...] | None = None

    def _frames(self) -> Iterator[np.ndarray]:
        raise NotImplementedError

    def __iter__(self) -> Iterator[np.ndarray]:
        for frame in self._frames():
            if frame.ndim == 2:
                frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
            elif frame.shape[2] == 4:
                frame = cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
            if self._shape is None:
                self._shape = frame.shape
            elif frame.shape != self._shape:
                raise InputError(
                    f"{self.name}: frame {self.frames_read} is {frame.shape[1]}x{frame.shape[0]}, "
                    f"but the first was {self._shape[1]}x{self._shape[0]}; all frames must have one size"
                )
            self.frames_read += 1
            yield frame

    def close(self) -> None:
        """Release the device or file."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _premature_end(read: int, announced: int | None) -> bool:
    """True when ``read`` frames fall short of ``announced``.

    Containers estimate their frame count from the duration for some codecs,
    and may be one frame off (or about 1% on long clips), so a shortfall of
    up to ``1 + announced // 100`` frames counts as a normal end.
    """
    return announced is not None and read < announced - (1 + announced // 100)


class _CaptureSource(FrameSource):
    """Frames from a ``cv2.VideoCapture`` that announces a frame count."""

    def __init__(self, capture: cv2.VideoCapture, name: str):
        super().__init__()
        self._capture = capture
        self.name = name
        fps = capture.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if np.isfinite(fps) and 0 < fps <= 1000 else None
        count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
        self.frame_count = int(count) if np.isfinite(count) and count > 0 else None

    def _frames(self):
        while True:
            ok, frame = self._capture.read()
            if not ok or frame is None:
                break
            yield frame
        if self.frames_read == 0:
            raise InputError(f"{self.name} holds no decodable frame (corrupt or truncated?)")
        if _premature_end(self.frames_read, self.frame_count):
            raise TruncatedInputError(
                f"{self.name} ended after {self.frames_read} of the {self.frame_count} frames it announces "
                f"(truncated or corrupt)"
            )

    def close(self) -> None:
        self._capture.release()


class VideoFileSource(_CaptureSource):
    """A video file (anything FFmpeg decodes, GIFs included)."""

    def __init__(self, path: str | os.PathLike):
        path = Path(path)
        if not path.exists():
            raise InputError(f"no such file: {path}")
        if not path.is_file():
            raise InputError(f"not a regular file: {path}")
        if not os.access(path, os.R_OK):
            raise InputError(f"cannot read {path}: permission denied")
        capture = cv2.VideoCapture(str(path))
        if not capture.isOpened():
            capture.release()
            raise InputError(f"cannot open video {path}: not a video OpenCV can decode, or corrupt or truncated")
        super().__init__(capture, f"video {path}")


class ImagePatternSource(_CaptureSource):
    """Numbered images named by a printf pattern such as ``frames/%05d.jpg`` (``cv2.CAP_IMAGES``)."""

    def __init__(self, pattern: str):
        folder = Path(pattern).parent
        if not folder.is_dir():
            raise InputError(f"no such folder: {folder} (in image pattern {pattern})")
        capture = cv2.VideoCapture(str(pattern), cv2.CAP_IMAGES)
        if not capture.isOpened():
            capture.release()
            raise InputError(f"no image matches the pattern {pattern}")
        super().__init__(capture, f"image sequence {pattern}")
        self.fps = None  # image sequences carry no frame rate


def _natural_key(path: Path):
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", path.name)]


class ImageFolderSource(FrameSource):
    """Every image file of a folder, in natural name order (``2.png`` before ``10.png``)."""

    def __init__(self, folder: str | os.PathLike):
        super().__init__()
        folder = Path(folder)
        if not folder.is_dir():
            raise InputError(f"no such folder: {folder}")
        try:
            entries = list(folder.iterdir())
        except OSError as exc:
            raise InputError(f"cannot list folder {folder}: {exc.strerror or exc}") from None
        self.files = sorted((p for p in entries if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()),
                            key=_natural_key)
        if not self.files:
            raise InputError(f"folder {folder} holds no images ({', '.join(sorted(IMAGE_SUFFIXES))})")
        self.name = f"image folder {folder}"
        self.frame_count = len(self.files)

    def _frames(self):
        for path in self.files:
            frame = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if frame is None:
                raise InputError(f"cannot read image {path}: unreadable, corrupt or not an image")
            yield frame


class CameraSource(FrameSource):
    """A camera by its OpenCV index; a camera never ends, so any failed read is an error."""

    def __init__(self, index: int):
        super().__init__()
        self.index = int(index)
        self.name = f"camera {self.index}"
        self._capture = cv2.VideoCapture(self.index)
        if not self._capture.isOpened():
            self._capture.release()
            raise InputError(f"cannot open camera {self.index}: no such device, or it is busy or not permitted")
        fps = self._capture.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if np.isfinite(fps) and 0 < fps <= 1000 else None

    def _frames(self):
        while True:
            ok, frame = self._capture.read()
            if not ok or frame is None:
                if self.frames_read == 0:
                    raise InputError(f"camera {self.index} opened but delivered no frame")
                raise InputError(f"camera {self.index} stopped delivering frames after {self.frames_read} frames")
            yield frame

    def close(self) -> None:
        self._capture.release()


class IterableSource(FrameSource):
    """Frames from any iterable of arrays (a generated clip, a list)."""

    def __init__(self, frames: Iterable[np.ndarray], *, name: str = "frames", fps: float | None = None,
                 frame_count: int | None = None):
        super().__init__()
        self._iterable = frames
        self.name = name
        self.fps = fps
        if frame_count is None and hasattr(frames, "__len__"):
            frame_count = len(frames)
        self.frame_count = frame_count

    def _frames(self):
        for i, frame in enumerate(self._iterable):
            if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim not in (2, 3) \
                    or (frame.ndim == 3 and frame.shape[2] not in (3, 4)):
                raise InputError(f"{self.name}: frame {i} is not an (H, W) or (H, W, 3) uint8 image")
            yield frame


def open_source(spec) -> FrameSource:
    """Open an input named on the command line.

    Parameters
    ----------
    spec : str, os.PathLike or int
        A camera index (an int, or a string of digits that is not an
        existing path), a printf pattern of numbered images (contains ``%``,
        e.g. ``frames/%05d.jpg``), a folder of images, or a video file.

    Raises
    ------
    InputError
        One line naming what cannot be opened and why.
    """
    if isinstance(spec, bool):
        raise TypeError(f"spec must be a path or a camera index, got bool {spec!r}")
    if isinstance(spec, int):
        return CameraSource(spec)
    if not isinstance(spec, (str, os.PathLike)):
        raise TypeError(f"spec must be a path or a camera index, got {type(spec).__name__} {spec!r}")
    text = os.fspath(spec)
    if text.isdigit() and not os.path.exists(text):
        return CameraSource(int(text))
    if "%" in Path(text).name:
        return ImagePatternSource(text)
    if os.path.isdir(text):
        return ImageFolderSource(text)
    return VideoFileSource(text)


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
        if self._file.closed:
            return
        self._file.close()
        if self.lines_written:
            publish(self._partial, self.path)
        else:
            discard(self._partial)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
