"""Frame sources: video files, image folders and patterns, cameras, bags and in-memory frames.

Every source is a :class:`FrameSource`: iterating it yields (H, W, 3) BGR
uint8 frames of one size, and :meth:`FrameSource.frames_with_time` yields them
with their timestamps (:class:`TimedFrame`). :func:`open_source` opens what a
command line names.
"""

from __future__ import annotations

import os
from pathlib import Path

from .bag import BAG_SUFFIXES, BagSource, is_bag
from .base import FrameSource, InputError, IterableSource, TimedFrame, TruncatedInputError
from .camera import CameraSource
from .files import IMAGE_SUFFIXES, ImageFolderSource, ImagePatternSource, VideoFileSource, quiet_opencv

__all__ = [
    "InputError", "TruncatedInputError", "TimedFrame", "FrameSource", "VideoFileSource", "ImagePatternSource",
    "ImageFolderSource", "CameraSource", "IterableSource", "BagSource", "open_source", "is_bag",
    "quiet_opencv", "IMAGE_SUFFIXES", "BAG_SUFFIXES",
]


def open_source(spec, *, topic: str | None = None) -> FrameSource:
    """Open an input named on the command line.

    Parameters
    ----------
    spec : str, os.PathLike or int
        A camera index (an int, or a string of digits that is not an
        existing path), a bag (``.mcap``, ``.db3``, ``.bag``, or a rosbag2
        folder holding ``metadata.yaml``), a printf pattern of numbered
        images (contains ``%``, e.g. ``frames/%05d.jpg``), a folder of
        images, or a video file.
    topic : str or None, keyword-only
        The image topic of a bag (see :class:`BagSource`); only for bags.

    Raises
    ------
    InputError
        One line naming what cannot be opened and why.
    """
    if isinstance(spec, bool):
        raise TypeError(f"spec must be a path or a camera index, got bool {spec!r}")
    if topic is not None and not is_bag(spec):
        raise InputError(f"a topic ({topic}) applies only to bags ({', '.join(BAG_SUFFIXES)} or a rosbag2 folder), "
                         f"not to {spec}")
    if isinstance(spec, int):
        return CameraSource(spec)
    if not isinstance(spec, (str, os.PathLike)):
        raise TypeError(f"spec must be a path or a camera index, got {type(spec).__name__} {spec!r}")
    text = os.fspath(spec)
    if text.isdigit() and not os.path.exists(text):
        return CameraSource(int(text))
    if is_bag(text):
        return BagSource(text, topic=topic)
    if "%" in Path(text).name:
        return ImagePatternSource(text)
    if os.path.isdir(text):
        return ImageFolderSource(text)
    return VideoFileSource(text)
