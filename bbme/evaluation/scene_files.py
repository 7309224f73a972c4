"""Sequences on disk (MOTChallenge layout, plus motion labels) and contact sheets of their frames.

``write_sequence(sequence, folder)`` writes::

    folder/seqinfo.ini      MOTChallenge's [Sequence] section
    folder/img1/000001.jpg  frame 1 (1-based, six digits; .png with image_format="png")
    folder/gt/gt.txt        frame,id,bb_left,bb_top,bb_width,bb_height,conf,class,visibility
    folder/labels.txt       frame,id,label   (one line per gt.txt line, same order)
    folder/scene.json       name, kind, camera, fps, frame_count and info (the scene spec)

``docs/SCENES.md`` states the format exactly.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np

from ..params import check_int
from .scene_checks import check_choice
from .sequence import Sequence

__all__ = ["write_sequence", "contact_sheet", "LABEL_COLOURS"]

#: BGR colour of each label in contact sheets.
LABEL_COLOURS = {"approaching": (40, 40, 230), "crossing": (0, 200, 255), "receding": (230, 160, 40),
                 "followed": (60, 200, 60), "": (200, 200, 200)}


def write_sequence(sequence: Sequence, folder, *, image_format: str = "jpg", jpeg_quality: int = 95,
                   overwrite: bool = False) -> Path:
    """Write ``sequence``'s frames and truth to ``folder`` in the MOTChallenge layout.

    Parameters
    ----------
    sequence : Sequence
    folder : str or path
        Created if absent. An existing ``seqinfo.ini``, ``img1/``, ``gt/``,
        ``labels.txt`` or ``scene.json`` there is an error unless ``overwrite``.
    image_format : {"jpg", "png"}
    jpeg_quality : int, 1..100
        For ``jpg`` frames (95 by default: the file adds little loss).
    overwrite : bool

    Returns
    -------
    Path
        ``folder``.
    """
    if not isinstance(sequence, Sequence):
        raise TypeError(f"sequence must be a bbme.evaluation.sequence.Sequence, got {type(sequence).__name__}")
    if not isinstance(folder, (str, os.PathLike)):
        raise TypeError(f"folder must be a path, got {type(folder).__name__}")
    check_choice("image_format", image_format, ("jpg", "png"))
    check_int("jpeg_quality", jpeg_quality, minimum=1, maximum=100)
    folder = Path(folder)
    entries = ("seqinfo.ini", "img1", "gt", "labels.txt", "scene.json")
    existing = [e for e in entries if (folder / e).exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{folder} already holds {', '.join(existing)}; pass overwrite=True to replace them")
    (folder / "img1").mkdir(parents=True, exist_ok=True)
    (folder / "gt").mkdir(exist_ok=True)
    for old in (folder / "img1").glob("*"):
        if old.is_file():
            old.unlink()
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if image_format == "jpg" else []
    count, height, width = 0, 0, 0
    for index, frame in enumerate(sequence.frames()):
        height, width = frame.shape[:2]
        path = folder / "img1" / f"{index + 1:06d}.{image_format}"
        if not cv2.imwrite(str(path), frame, params):
            raise OSError(f"could not write {path}")
        count += 1
    if count != sequence.frame_count:
        raise ValueError(f"sequence {sequence.name!r} announces {sequence.frame_count} frames but gave {count}")
    gt_lines, label_lines = [], []
    for index in range(sequence.frame_count):
        for box in sorted(sequence.boxes(index), key=lambda b: b.track_id):
            gt_lines.append(f"{index + 1},{box.track_id},{box.x0},{box.y0},{box.x1 - box.x0},{box.y1 - box.y0},1,1,1")
            label_lines.append(f"{index + 1},{box.track_id},{box.label}")
    (folder / "gt" / "gt.txt").write_text("".join(line + "\n" for line in gt_lines))
    (folder / "labels.txt").write_text("".join(line + "\n" for line in label_lines))
    rate = int(sequence.fps) if float(sequence.fps).is_integer() else sequence.fps
    (folder / "seqinfo.ini").write_text(
        "[Sequence]\n"
        f"name={sequence.name}\nimDir=img1\nframeRate={rate}\nseqLength={sequence.frame_count}\n"
        f"imWidth={width}\nimHeight={height}\nimExt=.{image_format}\n")
    meta = {"name": sequence.name, "kind": sequence.kind, "camera": sequence.camera, "fps": sequence.fps,
            "frame_count": sequence.frame_count, "info": sequence.info}
    (folder / "scene.json").write_text(json.dumps(meta, indent=1) + "\n")
    return folder


def contact_sheet(sequence: Sequence, *, count: int = 4, tile_width: int = 240) -> np.ndarray:
    """A strip of ``count`` evenly spaced frames with their truth boxes and labels drawn.

    Returns
    -------
    (h, count * tile_width + gaps, 3) uint8
    """
    if not isinstance(sequence, Sequence):
        raise TypeError(f"sequence must be a bbme.evaluation.sequence.Sequence, got {type(sequence).__name__}")
    count = check_int("count", count, minimum=1, maximum=max(1, sequence.frame_count))
    tile_width = check_int("tile_width", tile_width, minimum=32)
    picks = set(np.linspace(0, sequence.frame_count - 1, count).round().astype(int).tolist())
    tiles = []
    for index, frame in enumerate(sequence.frames()):
        if index not in picks:
            continue
        image = frame.copy()
        thickness = max(1, image.shape[1] // 320)
        for box in sequence.boxes(index):
            colour = LABEL_COLOURS[box.label]
            cv2.rectangle(image, (box.x0, box.y0), (box.x1 - 1, box.y1 - 1), colour, thickness)
            cv2.putText(image, box.label or "?", (box.x0 + 2, max(box.y0 - 4, 12)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4 * thickness, colour, thickness, cv2.LINE_AA)
        cv2.putText(image, f"{index}", (6, 18 * thickness), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * thickness,
                    (255, 255, 255), thickness, cv2.LINE_AA)
        scale = tile_width / image.shape[1]
        tiles.append(cv2.resize(image, (tile_width, int(round(image.shape[0] * scale))),
                                interpolation=cv2.INTER_AREA))
    gap = np.full((tiles[0].shape[0], 4, 3), 255, np.uint8)
    parts = []
    for tile in tiles:
        parts += [tile, gap]
    return np.hstack(parts[:-1])
