"""Reading ground truth: MOTChallenge ``gt.txt``, motion labels, OTB rectangles and DAVIS masks.

Every reader returns the truth as ``{frame index: [TruthBox, ...]}`` with
0-based frame indices and boxes in 0-based pixel coordinates, ``x1`` and
``y1`` exclusive, clipped to the frame; frames without a box are absent.
Each fails with :class:`GroundTruthError` naming the file and line (or
frame) and what is wrong. ``docs/EVALUATION.md`` states every format and
rule exactly.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import cv2
import numpy as np

from .sequence import LABELS, TruthBox

__all__ = [
    "GroundTruthError", "MOT_KEPT_CLASSES", "read_mot_gt", "is_class_list", "read_labels", "with_labels",
    "read_otb_gt", "mask_to_box", "read_davis_masks", "MASK_MIN_FRACTION",
]

#: MOTChallenge classes kept as moving objects: -1 (unspecified, MOT15), 1 pedestrian,
#: 2 person on vehicle, 3 car, 4 bicycle, 5 motorbike, 6 non-motorised vehicle. The rest
#: (7 static person, 8 distractor, 9-11 occluders, 12 reflection, 13 crowd) are dropped.
MOT_KEPT_CLASSES = frozenset({-1, 1, 2, 3, 4, 5, 6})

#: DAVIS masks: connected components smaller than this fraction of the mask's area are dropped.
MASK_MIN_FRACTION = 0.01


class GroundTruthError(ValueError):
    """A ground-truth file is missing, malformed or inconsistent with its frames."""


def _where(path, line_number: int) -> str:
    return f"{path}:{line_number}"


def _lines(path):
    """(line number, stripped text) of the non-blank, non-comment lines of ``path``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GroundTruthError(f"no such ground-truth file: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GroundTruthError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if line and not line.startswith("#"):
            yield number, line


def _numbers(fields, where: str, names) -> list[float]:
    values = []
    for field, name in zip(fields, names):
        try:
            value = float(field)
        except ValueError:
            raise GroundTruthError(f"{where}: {name} must be a number, got {field!r}") from None
        if not math.isfinite(value):
            raise GroundTruthError(f"{where}: {name} must be finite, got {field!r}")
        values.append(value)
    return values


def _integer(value: float, where: str, name: str) -> int:
    if value != int(value):
        raise GroundTruthError(f"{where}: {name} must be a whole number, got {value:g}")
    return int(value)


def _clipped_box(left: float, top: float, width: float, height: float, frame_size):
    """0-based exclusive integer box of a 1-based ``left, top, width, height`` box, clipped; None if empty."""
    # Pixel k (1-based) covers [k - 1, k) in 0-based coordinates; ends round half up.
    x0, y0 = math.floor(left - 1 + 0.5), math.floor(top - 1 + 0.5)
    x1, y1 = math.floor(left - 1 + width + 0.5), math.floor(top - 1 + height + 0.5)
    if frame_size is not None:
        frame_height, frame_width = frame_size
        x0, x1 = max(x0, 0), min(x1, frame_width)
        y0, y1 = max(y0, 0), min(y1, frame_height)
    if x1 <= x0 or y1 <= y0:
        return None
    return x0, y0, x1, y1


def _check_frame(frame: int, frame_count, where: str, first: int = 1) -> None:
    if frame < first:
        raise GroundTruthError(f"{where}: frame numbers start at {first}, got {frame}")
    if frame_count is not None and frame - first >= frame_count:
        raise GroundTruthError(f"{where}: frame {frame} is past the sequence's {frame_count} frames")


_MOT_FIELDS = ("frame", "id", "bb_left", "bb_top", "bb_width", "bb_height", "conf", "class", "visibility")


def read_mot_gt(path, *, frame_count: int | None = None, frame_size: tuple[int, int] | None = None,
                kept_classes=MOT_KEPT_CLASSES) -> dict[int, list[TruthBox]]:
    """Read a MOTChallenge ``gt.txt``.

    One box per line: ``frame,id,bb_left,bb_top,bb_width,bb_height[,conf,class,visibility,...]``,
    frames from 1, ``bb_left, bb_top`` the 1-based pixel of the box's top-left
    corner. Rows with ``conf`` 0 are ignored (MOTChallenge's "ignore"), rows
    of a class outside :data:`MOT_KEPT_CLASSES` and rows with visibility 0
    are dropped; further columns are ignored.

    Parameters
    ----------
    path : path-like
    frame_count : int or None
        Frames of the sequence; a box on a later frame is an error.
    frame_size : (height, width) or None
        Boxes are clipped to the frame; a box wholly outside it is dropped.
    kept_classes : set of int or None
        The classes kept; None keeps every class (for ids that index a
        class list of the tool that wrote the file, see :func:`is_class_list`).

    Returns
    -------
    dict of frame index (0-based) -> list of TruthBox
        Labels are ``""``; see :func:`with_labels`.
    """
    truth: dict[int, list[TruthBox]] = {}
    seen: set[tuple[int, int]] = set()
    for number, line in _lines(path):
        where = _where(path, number)
        fields = [f.strip() for f in line.split(",")]
        if len(fields) < 6:
            raise GroundTruthError(f"{where}: expected at least 6 comma-separated fields "
                                   f"(frame,id,bb_left,bb_top,bb_width,bb_height), got {len(fields)}: {line!r}")
        values = _numbers(fields[:9], where, _MOT_FIELDS)
        frame = _integer(values[0], where, "frame")
        track = _integer(values[1], where, "id")
        left, top, width, height = values[2:6]
        if width <= 0 or height <= 0:
            raise GroundTruthError(f"{where}: bb_width and bb_height must be positive, got {width:g}, {height:g}")
        _check_frame(frame, frame_count, where)
        if (frame, track) in seen:
            raise GroundTruthError(f"{where}: a second box for id {track} in frame {frame}")
        seen.add((frame, track))
        if len(values) > 6 and values[6] == 0:
            continue  # conf 0: MOTChallenge's "ignore" rows
        if len(values) > 7 and kept_classes is not None and _integer(values[7], where, "class") not in kept_classes:
            continue
        if len(values) > 8 and values[8] <= 0:
            continue  # wholly occluded
        box = _clipped_box(left, top, width, height, frame_size)
        if box is not None:
            truth.setdefault(frame - 1, []).append(TruthBox(track, *box))
    return truth


def is_class_list(path) -> bool:
    """True when ``path`` lists class names, one per line, as CVAT's MOT export writes ``gt/labels.txt``.

    Such a file names the classes that ``gt.txt``'s class ids index; it holds
    no motion labels.
    """
    lines = [line for _, line in _lines(path)]
    return bool(lines) and all("," not in line for line in lines)


def read_labels(path, *, frame_count: int | None = None) -> dict:
    """Read motion labels: ``id,label`` lines (a whole track) and ``frame,id,label`` lines (one box).

    ``label`` is one of :data:`LABELS`, empty for "unlabelled"; frames count
    from 1. A ``frame,id,label`` line overrides its track's ``id,label`` in
    that frame.

    Returns
    -------
    dict
        ``track_id -> label`` and ``(frame index (0-based), track_id) -> label``.
    """
    known = tuple(label for label in LABELS if label)  # named in messages; "" is accepted too
    labels: dict = {}
    for number, line in _lines(path):
        where = _where(path, number)
        fields = [f.strip() for f in line.split(",")]
        if len(fields) not in (2, 3):
            raise GroundTruthError(f"{where}: expected 'id,label' or 'frame,id,label', got {line!r}")
        numbers = _numbers(fields[:-1], where, ("frame", "id") if len(fields) == 3 else ("id",))
        ids = [_integer(value, where, name) for value, name in zip(numbers, ("frame", "id")[-len(numbers):])]
        if len(ids) == 2:
            _check_frame(ids[0], frame_count, where)
        key = ids[0] if len(ids) == 1 else (ids[0] - 1, ids[1])
        if fields[-1] not in LABELS:
            raise GroundTruthError(f"{where}: label must be one of {known}, got {fields[-1]!r}")
        if key in labels:
            raise GroundTruthError(f"{where}: a second label for " +
                                   (f"id {key}" if len(ids) == 1 else f"id {ids[1]} in frame {ids[0]}"))
        labels[key] = fields[-1]
    return labels


def with_labels(truth, labels) -> dict[int, list[TruthBox]]:
    """``truth`` with labels from ``labels`` (as :func:`read_labels` returns); unnamed boxes keep theirs."""
    def label(index, box):
        return labels.get((index, box.track_id), labels.get(box.track_id, box.label))

    return {
        index: [TruthBox(b.track_id, b.x0, b.y0, b.x1, b.y1, label(index, b)) for b in boxes]
        for index, boxes in truth.items()
    }


_OTB_SPLIT = re.compile(r"[,\s]+")


def read_otb_gt(path, *, frame_count: int | None = None, frame_size: tuple[int, int] | None = None,
                track_id: int = 1, label: str = "") -> dict[int, list[TruthBox]]:
    """Read an OTB ``groundtruth_rect.txt``: line ``k`` is ``x,y,w,h`` of frame ``k`` (1-based).

    Fields are separated by commas, tabs or spaces; ``x, y`` is the 1-based
    pixel of the box's top-left corner (OTB's MATLAB convention). A line
    with ``w`` or ``h`` at most 0, or a field ``NaN``, marks a frame without
    the target. With ``frame_count`` given, the file must have exactly one
    line per frame.
    """
    truth: dict[int, list[TruthBox]] = {}
    lines = 0
    for number, line in _lines(path):
        where = _where(path, number)
        lines += 1
        fields = [f for f in _OTB_SPLIT.split(line) if f]
        if len(fields) != 4:
            raise GroundTruthError(f"{where}: expected 4 fields x,y,w,h, got {len(fields)}: {line!r}")
        if any(f.lower() == "nan" for f in fields):
            continue
        x, y, w, h = _numbers(fields, where, ("x", "y", "w", "h"))
        _check_frame(lines, frame_count, where)
        if w <= 0 or h <= 0:
            continue
        box = _clipped_box(x, y, w, h, frame_size)
        if box is not None:
            truth[lines - 1] = [TruthBox(track_id, *box, label=label)]
    if frame_count is not None and lines != frame_count:
        raise GroundTruthError(f"{path}: has {lines} box lines for {frame_count} frames; OTB needs one per frame")
    return truth


def mask_to_box(mask: np.ndarray, *, min_fraction: float = MASK_MIN_FRACTION):
    """The box of a binary object mask, after dropping specks.

    Parameters
    ----------
    mask : (H, W) uint8 or bool
        Foreground where the value is at least 128 (DAVIS masks are 0/255), or True.
    min_fraction : float
        Connected components (8-connected) smaller than this fraction of
        the mask's foreground area are dropped.

    Returns
    -------
    (x0, y0, x1, y1) or None
        0-based, exclusive ends; None for an empty mask.
    """
    if not isinstance(mask, np.ndarray) or mask.ndim != 2:
        raise TypeError(f"mask must be a 2-D numpy array, got {type(mask).__name__} {getattr(mask, 'shape', '')}")
    if not 0 <= min_fraction < 1:
        raise ValueError(f"min_fraction must be in [0, 1), got {min_fraction!r}")
    foreground = (mask if mask.dtype == bool else mask >= 128).astype(np.uint8)
    count, _, stats, _ = cv2.connectedComponentsWithStats(foreground, connectivity=8)
    areas = stats[1:, cv2.CC_STAT_AREA]
    if areas.size == 0:
        return None
    kept = stats[1:][areas >= min_fraction * areas.sum()]
    x0 = kept[:, cv2.CC_STAT_LEFT].min()
    y0 = kept[:, cv2.CC_STAT_TOP].min()
    x1 = (kept[:, cv2.CC_STAT_LEFT] + kept[:, cv2.CC_STAT_WIDTH]).max()
    y1 = (kept[:, cv2.CC_STAT_TOP] + kept[:, cv2.CC_STAT_HEIGHT]).max()
    return int(x0), int(y0), int(x1), int(y1)


def read_davis_masks(folder, *, frame_count: int | None = None, frame_size: tuple[int, int] | None = None,
                     track_id: int = 1, label: str = "",
                     min_fraction: float = MASK_MIN_FRACTION) -> dict[int, list[TruthBox]]:
    """One box per frame from a folder of DAVIS masks ``00000.png, 00001.png, ...`` (frame 0 first).

    The masks must be numbered from 0 without gaps, one per frame when
    ``frame_count`` is given, each of ``frame_size`` when given. An empty
    mask is a frame without the object.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise GroundTruthError(f"no such mask folder: {folder}")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".png")
    if not files:
        raise GroundTruthError(f"mask folder {folder} holds no .png masks")
    truth: dict[int, list[TruthBox]] = {}
    for index, path in enumerate(files):
        if not path.stem.isdigit() or int(path.stem) != index:
            raise GroundTruthError(f"{path}: masks must be numbered 00000.png, 00001.png, ... without gaps; "
                                   f"expected number {index} here")
        mask = cv2.imread(os.fspath(path), cv2.IMREAD_GRAYSCALE)
        if mask is None:
            raise GroundTruthError(f"{path}: unreadable, corrupt or not an image")
        if frame_size is not None and mask.shape != tuple(frame_size):
            raise GroundTruthError(f"{path}: mask is {mask.shape[1]}x{mask.shape[0]}, "
                                   f"the frames are {frame_size[1]}x{frame_size[0]}")
        box = mask_to_box(mask, min_fraction=min_fraction)
        if box is not None:
            truth[index] = [TruthBox(track_id, *box, label=label)]
    if frame_count is not None and len(files) != frame_count:
        raise GroundTruthError(f"{folder}: has {len(files)} masks for {frame_count} frames; DAVIS needs one per frame")
    return truth
