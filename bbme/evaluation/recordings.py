"""Sequences from recordings on disk, in the layouts of ``docs/EVALUATION.md``, and a MOTChallenge writer.

:func:`load_sequence` recognises, in this order:

1. a **MOTChallenge folder**: ``gt/gt.txt``, frames in ``img1/`` (or the
   ``imDir`` of ``seqinfo.ini``) or else the one video file in the folder,
   optional ``seqinfo.ini`` (``frameRate``, ``seqLength``), labels in
   ``gt/labels.txt`` or ``labels.txt``, and ``sequence.json`` (kind, camera
   and info, as :func:`write_mot` writes it);
2. an **OTB folder**: ``groundtruth_rect.txt`` and frames in ``img/``;
3. a **DAVIS sequence**: ``ROOT/JPEGImages/RES/SEQ`` with masks in
   ``ROOT/Annotations/RES/SEQ``;
4. a **video file or image folder with its truth beside it**: ``clip.mp4``
   with ``clip.gt.txt`` (MOTChallenge lines) and optionally
   ``clip.labels.txt``; a folder ``frames/`` with ``frames.gt.txt`` and
   ``frames.labels.txt``.

Labels come from a labels file where there is one, else from the boxes
(:mod:`bbme.evaluation.labels`).
"""

from __future__ import annotations

import configparser
import json
import math
import os
import warnings
from pathlib import Path

import cv2

from ..video import ImageFolderSource, InputError, open_source
from .groundtruth import (MOT_KEPT_CLASSES, GroundTruthError, is_class_list, read_davis_masks, read_labels,
                          read_mot_gt, read_otb_gt, with_labels)
from .labels import derive_labels
from .sequence import Sequence

__all__ = ["DEFAULT_FPS", "VIDEO_SUFFIXES", "load_sequence", "load_mot", "load_beside", "load_otb",
           "load_davis", "write_mot", "read_seqinfo", "mot_frames"]

#: What :func:`write_mot` records of the sequence beside its MOTChallenge files.
SEQUENCE_FILE = "sequence.json"
#: Frame rate assumed, with a warning, where neither the caller nor the recording gives one.
DEFAULT_FPS = 25.0
#: File suffixes taken for the video of a MOTChallenge folder without image folder.
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm", ".mpg", ".mpeg", ".gif")


def _probe(frames: str) -> tuple[int, tuple[int, int], float | None]:
    """(frame count, (height, width), declared fps) of a video file or image folder, by reading it."""
    source = open_source(frames)
    try:
        first = next(iter(source), None)
        if first is None:
            raise InputError(f"{source.name} holds no frame")
        count = source.frame_count if isinstance(source, ImageFolderSource) else None
        fps = source.fps
    finally:
        source.close()
    if count is None:  # containers may only estimate their length: count by decoding
        capture = cv2.VideoCapture(frames)
        count = 0
        while capture.grab():
            count += 1
        capture.release()
    return count, first.shape[:2], fps


def _frames(spec: str):
    def frames():
        source = open_source(spec)
        try:
            yield from source
        finally:
            source.close()
    return frames


def _choose_fps(fps, declared, where: str) -> float:
    if fps is not None:
        if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not (math.isfinite(fps) and fps > 0):
            raise ValueError(f"fps must be a positive number, got {fps!r}")
        return float(fps)
    if declared:
        return float(declared)
    warnings.warn(f"bbme: {where} declares no frame rate; assuming {DEFAULT_FPS:g} fps (pass fps= to set it)",
                  RuntimeWarning, stacklevel=3)
    return DEFAULT_FPS


def _labelled(truth, labels, *, fps: float, frame_width: int):
    """(truth with labels, where they came from); ``labels`` is a labels file, ``"given"`` or None (derive)."""
    if labels == "given":
        return truth, "given"
    if labels is not None:
        return with_labels(truth, read_labels(labels)), str(labels)
    return with_labels(truth, derive_labels(truth, fps=fps, frame_width=frame_width)), "derived from the boxes"


def _first_existing(*paths: Path) -> Path | None:
    return next((p for p in paths if p.is_file()), None)


def read_seqinfo(folder: Path) -> dict:
    """The ``[Sequence]`` entries of a MOTChallenge folder's ``seqinfo.ini`` (none: an empty dict).

    Raises :class:`GroundTruthError` for a file that is not an ini file, has no
    such section, or gives a frame rate or length that is not a positive number.
    """
    path = folder / "seqinfo.ini"
    if not path.is_file():
        return {}
    parser = configparser.ConfigParser()
    try:
        parser.read(path, encoding="utf-8")
    except configparser.Error as exc:
        raise GroundTruthError(f"{path}: not an ini file ({exc})") from None
    if "Sequence" not in parser:
        raise GroundTruthError(f"{path}: has no [Sequence] section")
    section = parser["Sequence"]
    info = {key: section[key] for key in ("name", "imDir", "frameRate", "seqLength") if key in section}
    for key in ("frameRate", "seqLength"):
        if key in info:
            try:
                value = float(info[key])
            except ValueError:
                raise GroundTruthError(f"{path}: {key} must be a number, got {info[key]!r}") from None
            if not (math.isfinite(value) and value > 0):
                raise GroundTruthError(f"{path}: {key} must be positive, got {info[key]!r}")
            info[key] = value
    return info


def mot_frames(folder: Path, info: dict) -> Path:
    """Where a MOTChallenge folder's frames are: its image folder (``imDir``, else ``img1``), or its one video."""
    images = folder / info.get("imDir", "img1")
    if images.is_dir():
        return images
    videos = sorted(p for p in folder.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES and p.is_file())
    if len(videos) == 1:
        return videos[0]
    if videos:
        raise GroundTruthError(f"{folder}: no {images.name}/ folder and several videos "
                               f"({', '.join(p.name for p in videos)}); keep one")
    raise GroundTruthError(f"{folder}: no frames: neither a {images.name}/ folder nor a video file")


def _sequence(name, frames: Path, truth_reader, *, labels, fps, declared_fps, kind, camera, info):
    try:
        count, size, source_fps = _probe(os.fspath(frames))
    except InputError as exc:
        raise GroundTruthError(str(exc)) from None
    fps = _choose_fps(fps, declared_fps or source_fps, str(frames))
    truth = truth_reader(count, size)
    truth, labels_from = _labelled(truth, labels, fps=fps, frame_width=size[1])
    info = {**info, "frames_path": str(frames), "labels": labels_from, "width": size[1], "height": size[0]}
    return Sequence(name=name, frames=_frames(os.fspath(frames)), frame_count=count, fps=fps, truth=truth,
                    kind=kind, camera=camera, info=info)


def load_mot(folder, *, name: str | None = None, fps: float | None = None, kind: str = "real",
             camera: str = "", info: dict | None = None) -> Sequence:
    """A MOTChallenge sequence folder (see the module docstring)."""
    folder = Path(folder)
    gt = folder / "gt" / "gt.txt"
    if not gt.is_file():
        raise GroundTruthError(f"{folder}: no gt/gt.txt (a MOTChallenge sequence folder has one)")
    seqinfo = read_seqinfo(folder)
    frames = mot_frames(folder, seqinfo)

    labels = _first_existing(folder / "gt" / "labels.txt", folder / "labels.txt")
    kept_classes = MOT_KEPT_CLASSES
    if labels is not None and is_class_list(labels):
        # CVAT's MOT export: class ids index this list of names, not MOTChallenge's classes.
        labels, kept_classes = None, None

    def truth(count, size):
        if "seqLength" in seqinfo and int(seqinfo["seqLength"]) != count:
            raise GroundTruthError(f"{folder / 'seqinfo.ini'}: seqLength is {int(seqinfo['seqLength'])} "
                                   f"but {frames} holds {count} frames")
        return read_mot_gt(gt, frame_count=count, frame_size=size, kept_classes=kept_classes)

    written = _sequence_meta(folder)  # what write_mot recorded of the sequence, if it wrote this folder
    return _sequence(name or seqinfo.get("name") or folder.name, frames, truth, labels=labels, fps=fps,
                     declared_fps=seqinfo.get("frameRate"), kind=written.get("kind", kind),
                     camera=camera or written.get("camera", ""),
                     info={**written.get("info", {}), "format": "MOTChallenge", "truth_path": str(gt), **(info or {})})


def _sequence_meta(folder: Path) -> dict:
    """``folder/sequence.json`` as written by :func:`write_mot`, or ``{}``."""
    path = folder / SEQUENCE_FILE
    if not path.is_file():
        return {}
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise GroundTruthError(f"{path}: not readable JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise GroundTruthError(f"{path}: expected a JSON object, got {type(meta).__name__}")
    return meta


def _beside(path: Path, suffix: str) -> Path:
    return path.with_name(path.name + suffix) if path.is_dir() else path.with_suffix(suffix)


def load_beside(path, *, name: str | None = None, fps: float | None = None, kind: str = "real",
                camera: str = "", info: dict | None = None) -> Sequence:
    """A video ``clip.mp4`` with ``clip.gt.txt`` beside it, or a folder ``frames/`` with ``frames.gt.txt``."""
    path = Path(path)
    gt = _beside(path, ".gt.txt")
    if not gt.is_file():
        raise GroundTruthError(f"{path}: no ground truth beside it (looked for {gt})")
    labels = _first_existing(_beside(path, ".labels.txt"))
    stem = path.name if path.is_dir() else path.stem
    return _sequence(name or stem, path, lambda count, size: read_mot_gt(gt, frame_count=count, frame_size=size),
                     labels=labels, fps=fps, declared_fps=None, kind=kind, camera=camera,
                     info={"format": "MOTChallenge", "truth_path": str(gt), **(info or {})})


def load_otb(folder, *, name: str | None = None, fps: float | None = None, label: str = "",
             kind: str = "real", camera: str = "", info: dict | None = None) -> Sequence:
    """An OTB sequence folder: ``img/`` and ``groundtruth_rect.txt``; ``label`` for its one target."""
    folder = Path(folder)
    gt = folder / "groundtruth_rect.txt"
    if not gt.is_file():
        raise GroundTruthError(f"{folder}: no groundtruth_rect.txt (an OTB sequence folder has one)")
    if not (folder / "img").is_dir():
        raise GroundTruthError(f"{folder}: no img/ folder of frames")

    def truth(count, size):
        return read_otb_gt(gt, frame_count=count, frame_size=size, label=label)

    return _sequence(name or folder.name, folder / "img", truth, labels="given" if label else None, fps=fps,
                     declared_fps=None, kind=kind, camera=camera,
                     info={"format": "OTB", "truth_path": str(gt), **(info or {})})


def load_davis(root, sequence: str, *, resolution: str = "480p", fps: float = 24.0, label: str = "",
               kind: str = "real", camera: str = "", info: dict | None = None) -> Sequence:
    """A DAVIS sequence: frames ``ROOT/JPEGImages/RES/SEQ/*.jpg``, masks ``ROOT/Annotations/RES/SEQ/*.png``.

    DAVIS records at 24 fps. Masks become boxes by
    :func:`~bbme.evaluation.groundtruth.mask_to_box`; the one object is
    track 1, labelled ``label`` (or by the boxes when ``label`` is empty).
    """
    root = Path(root)
    frames = root / "JPEGImages" / resolution / sequence
    masks = root / "Annotations" / resolution / sequence
    for folder in (frames, masks):
        if not folder.is_dir():
            raise GroundTruthError(f"DAVIS sequence {sequence!r}: no folder {folder}")

    def truth(count, size):
        return read_davis_masks(masks, frame_count=count, frame_size=size, label=label)

    return _sequence(sequence, frames, truth, labels="given" if label else None, fps=fps, declared_fps=None,
                     kind=kind, camera=camera, info={"format": "DAVIS", "truth_path": str(masks), **(info or {})})


def _davis_root(path: Path) -> Path | None:
    """ROOT of a path ``ROOT/JPEGImages/RES/SEQ`` whose masks folder exists, else None."""
    if len(path.parts) < 4 or path.parent.parent.name != "JPEGImages":
        return None
    root = path.parents[2]
    return root if (root / "Annotations" / path.parent.name / path.name).is_dir() else None


def _load_davis_path(path: Path, *, name=None, fps=None, camera=""):
    sequence = load_davis(_davis_root(path), path.name, resolution=path.parent.name,
                          fps=24.0 if fps is None else fps, camera=camera)
    if name:
        sequence.name = name
    return sequence


#: (what it is, test, loader) in the order :func:`load_sequence` tries them.
LAYOUTS = (
    ("a MOTChallenge folder (gt/gt.txt)", lambda p: p.is_dir() and (p / "gt" / "gt.txt").is_file(), load_mot),
    ("an OTB folder (groundtruth_rect.txt)", lambda p: p.is_dir() and (p / "groundtruth_rect.txt").is_file(),
     load_otb),
    ("a DAVIS sequence (JPEGImages/RES/SEQ beside Annotations/RES/SEQ)",
     lambda p: p.is_dir() and _davis_root(p) is not None, _load_davis_path),
    ("a video or image folder with NAME.gt.txt beside it", lambda p: _beside(p, ".gt.txt").is_file(), load_beside),
)


def load_sequence(path, *, name: str | None = None, fps: float | None = None, camera: str = "") -> Sequence:
    """The sequence with ground truth at ``path``, in any layout of the module docstring.

    Parameters
    ----------
    path : path-like
        A MOTChallenge or OTB folder, a DAVIS image folder, or a video or
        image folder with its ``.gt.txt`` beside it.
    name : str or None
        Name in reports (default: from ``seqinfo.ini`` or the path).
    fps : float or None
        Frame rate, overriding the recording's (DAVIS: 24; otherwise
        ``seqinfo.ini``'s or the video's, else 25 with a warning).
    camera : str
        How the camera moves, for grouping results.

    Raises
    ------
    GroundTruthError
        When ``path`` is none of the layouts, or its files are malformed.
    """
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"path must be a path, got {type(path).__name__} {path!r}")
    path = Path(path)
    if not path.exists():
        raise GroundTruthError(f"no such file or folder: {path}")
    for _, test, loader in LAYOUTS:
        if test(path):
            return loader(path, name=name, fps=fps, camera=camera)
    looked = "; ".join(what for what, _, _ in LAYOUTS)
    raise GroundTruthError(f"{path}: no ground truth found; expected {looked}")


def _label_lines(sequence: Sequence) -> list[str]:
    """labels.txt lines: ``id,label`` for a track of one label, ``frame,id,label`` lines otherwise."""
    per_track: dict[int, set[str]] = {}
    for boxes in sequence.truth.values():
        for box in boxes:
            per_track.setdefault(box.track_id, set()).add(box.label)
    lines = [f"{track},{next(iter(labels))}" for track, labels in sorted(per_track.items())
             if len(labels) == 1 and "" not in labels]
    mixed = {track for track, labels in per_track.items() if len(labels) > 1}
    for index in sorted(sequence.truth):
        for box in sorted(sequence.truth[index], key=lambda b: b.track_id):
            if box.track_id in mixed and box.label:
                lines.append(f"{index + 1},{box.track_id},{box.label}")
    return lines


def write_mot(sequence: Sequence, folder, *, image_suffix: str = ".png", jpeg_quality: int = 95) -> Path:
    """Write ``sequence`` as a MOTChallenge folder that :func:`load_mot` reads back to the same sequence.

    ``folder/img1/000001.png ...`` (or ``.jpg`` at ``jpeg_quality``),
    ``folder/gt/gt.txt`` (``bb_left = x0 + 1``, conf 1, class 1, visibility
    1), ``folder/gt/labels.txt`` when any box has a label,
    ``folder/seqinfo.ini``, and ``folder/sequence.json`` (the name, kind,
    camera, frame rate, frame count and ``info``, which :func:`load_mot`
    restores). ``folder`` must be absent or empty, so nothing is ever
    overwritten.

    Returns
    -------
    Path
        ``folder``.
    """
    if not isinstance(sequence, Sequence):
        raise TypeError(f"sequence must be a Sequence, got {type(sequence).__name__}")
    if image_suffix not in (".png", ".jpg"):
        raise ValueError(f"image_suffix must be '.png' or '.jpg', got {image_suffix!r}")
    if isinstance(jpeg_quality, bool) or not isinstance(jpeg_quality, int) or not 1 <= jpeg_quality <= 100:
        raise ValueError(f"jpeg_quality must be an int in 1..100, got {jpeg_quality!r}")
    folder = Path(folder)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ValueError(f"folder must be absent or an empty folder, got {folder} (not empty)")
    (folder / "img1").mkdir(parents=True, exist_ok=True)
    (folder / "gt").mkdir(exist_ok=True)
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if image_suffix == ".jpg" else []
    count, size = 0, (0, 0)
    for count, frame in enumerate(sequence.frames(), start=1):
        size = frame.shape[:2]
        if not cv2.imwrite(os.fspath(folder / "img1" / f"{count:06d}{image_suffix}"), frame, params):
            raise OSError(f"cannot write {folder / 'img1' / f'{count:06d}{image_suffix}'}")
    if count != sequence.frame_count:
        raise ValueError(f"sequence {sequence.name!r} announces {sequence.frame_count} frames "
                         f"but delivered {count}")
    rows = [f"{index + 1},{b.track_id},{b.x0 + 1},{b.y0 + 1},{b.width},{b.y1 - b.y0},1,1,1"
            for index in sorted(sequence.truth) for b in sorted(sequence.truth[index], key=lambda b: b.track_id)]
    (folder / "gt" / "gt.txt").write_text("".join(row + "\n" for row in rows), encoding="utf-8")
    labels = _label_lines(sequence)
    if labels:
        (folder / "gt" / "labels.txt").write_text("".join(line + "\n" for line in labels), encoding="utf-8")
    (folder / "seqinfo.ini").write_text(
        "[Sequence]\n"
        f"name={sequence.name}\nimDir=img1\nframeRate={sequence.fps:g}\nseqLength={count}\n"
        f"imWidth={size[1]}\nimHeight={size[0]}\nimExt={image_suffix}\n", encoding="utf-8")
    meta = {"name": sequence.name, "kind": sequence.kind, "camera": sequence.camera, "fps": sequence.fps,
            "frame_count": sequence.frame_count, "info": sequence.info}
    (folder / SEQUENCE_FILE).write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")
    return folder
