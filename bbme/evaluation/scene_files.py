"""Generated sequences on disk, and contact sheets of their frames.

``write_sequence(sequence, folder)`` writes a sequence in the MOTChallenge
layout that :func:`bbme.evaluation.recordings.write_mot` writes and
:func:`bbme.evaluation.load_sequence` reads (``docs/EVALUATION.md``); its
``sequence.json`` carries the scene spec (``info["spec"]``), from which
:func:`~bbme.evaluation.scenes.spec_from_dict` rebuilds the scene.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import cv2
import numpy as np

from ..params import check_int
from .recordings import SEQUENCE_FILE, write_mot
from .scene_checks import check_choice
from .sequence import Sequence

__all__ = ["write_sequence", "contact_sheet", "LABEL_COLOURS"]

#: BGR colour of each label in contact sheets.
LABEL_COLOURS = {"approaching": (40, 40, 230), "crossing": (0, 200, 255), "receding": (230, 160, 40),
                 "followed": (60, 200, 60), "": (200, 200, 200)}

#: What :func:`write_sequence` writes in its folder.
WRITTEN = ("seqinfo.ini", "img1", "gt", SEQUENCE_FILE)


def write_sequence(sequence: Sequence, folder, *, image_format: str = "jpg", jpeg_quality: int = 95,
                   overwrite: bool = False) -> Path:
    """Write ``sequence``'s frames and truth to ``folder`` in the MOTChallenge layout.

    Parameters
    ----------
    sequence : Sequence
    folder : str or path
        Created if absent; otherwise it must be empty, or hold only what an
        earlier ``write_sequence`` wrote and ``overwrite`` be true.
    image_format : {"jpg", "png"}
    jpeg_quality : int, 1..100
        For ``jpg`` frames (95 by default: the file adds little loss).
    overwrite : bool
        Replace an earlier ``write_sequence``'s files in ``folder``.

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
    existing = [e for e in WRITTEN if (folder / e).exists()]
    if existing and not overwrite:
        raise FileExistsError(f"{folder} already holds {', '.join(existing)}; pass overwrite=True to replace them")
    for entry in existing:
        path = folder / entry
        shutil.rmtree(path) if path.is_dir() else path.unlink()
    return write_mot(sequence, folder, image_suffix=f".{image_format}", jpeg_quality=jpeg_quality)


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
