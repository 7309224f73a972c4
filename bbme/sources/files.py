"""Frame sources on files: video files, numbered image patterns and folders of images.

Timestamps are frame index / fps where the file declares a frame rate (see
:class:`bbme.sources.base.FrameSource`).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import cv2
import numpy as np

from .base import FrameSource, InputError, TruncatedInputError

__all__ = ["VideoFileSource", "ImagePatternSource", "ImageFolderSource", "IMAGE_SUFFIXES", "quiet_opencv"]

#: Image suffixes an input folder is scanned for.
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm", ".pbm", ".jp2"}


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
