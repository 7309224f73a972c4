"""What a batch reads: recordings named on the command line or in list files.

A *recording* is one stream of frames: a video file, a folder of images, a
bag (``.mcap``, ``.db3``, ``.bag`` or a rosbag2 folder), or a MOTChallenge
folder (``gt/gt.txt`` beside ``img1/`` or one video); OTB and DAVIS folders
are taken too. A text file (``.txt`` or ``.list``) lists recordings, one
path per line, relative to the list's own folder; ``#`` starts a comment.

Each recording gets an id that names its outputs: the file or folder name,
then ``-`` and eight hex digits of a hash of its resolved path, so that two
``drive.mp4`` of two robots never share outputs and a rerun finds the same
names again whatever else it is given.
"""

from __future__ import annotations

import hashlib
import os
import re
from dataclasses import dataclass
from pathlib import Path

from ..evaluation.groundtruth import GroundTruthError
from ..evaluation.recordings import LAYOUTS, mot_frames, read_seqinfo
from ..sources import IMAGE_SUFFIXES, InputError, is_bag, open_source

__all__ = ["LIST_SUFFIXES", "Recording", "discover", "read_list", "recording_id"]

#: Suffixes of text files that list recordings.
LIST_SUFFIXES = (".txt", ".list")

_UNSAFE = re.compile(r"[^A-Za-z0-9._+-]+")


@dataclass(frozen=True)
class Recording:
    """One recording to process.

    Attributes
    ----------
    id : str
        Unique, stable name of its outputs (see the module docstring).
    path : str
        The input as resolved (absolute).
    frames : str
        What :func:`bbme.sources.open_source` opens: ``path`` itself, or the
        frames inside a MOTChallenge or OTB folder.
    kind : str
        ``"video"``, ``"images"``, ``"bag"`` or ``"mot"`` (any layout with
        ground truth in the folder).
    truth : bool
        Whether ground truth sits beside it (:func:`bbme.evaluation.load_sequence`
        finds a layout), so the run scores it.
    frame_count : int or None
        Frames its source announces (``None`` where unknown).
    fps : float or None
        Its declared frame rate.
    topic : str or None
        The image topic of a bag.
    """

    id: str
    path: str
    frames: str
    kind: str
    truth: bool
    frame_count: int | None = None
    fps: float | None = None
    topic: str | None = None


def recording_id(path: str | os.PathLike) -> str:
    """The id of the recording at ``path``: its name and a hash of its resolved path."""
    resolved = os.path.realpath(path)
    name = Path(resolved).name
    stem = name if os.path.isdir(resolved) else Path(name).stem
    digest = hashlib.sha256(resolved.encode("utf-8", "surrogateescape")).hexdigest()[:8]
    return f"{_UNSAFE.sub('_', stem) or 'recording'}-{digest}"


def read_list(path: str | os.PathLike) -> list[str]:
    """The paths a list file names, relative ones taken from the list's folder.

    Raises
    ------
    InputError
        If the list cannot be read.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read the list {path}: {getattr(exc, 'strerror', None) or exc}") from None
    entries = []
    for line in text.splitlines():
        entry = line.split("#", 1)[0].strip()
        if entry:
            entries.append(entry if os.path.isabs(entry) else os.path.join(path.parent, entry))
    return entries


def _is_list(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in LIST_SUFFIXES


def _kind_and_frames(path: Path) -> tuple[str, Path, bool]:
    """(kind, what to open, has truth) of one recording path; InputError for what is none."""
    truth = any(test(path) for _, test, _ in LAYOUTS)
    if is_bag(path):
        return "bag", path, False
    if path.is_dir():
        if (path / "gt" / "gt.txt").is_file():
            try:
                return "mot", mot_frames(path, read_seqinfo(path)), True
            except GroundTruthError as exc:
                raise InputError(str(exc)) from None
        if (path / "groundtruth_rect.txt").is_file() and (path / "img").is_dir():
            return "mot", path / "img", True
        if not any(p.suffix.lower() in IMAGE_SUFFIXES for p in path.iterdir()):
            raise InputError(f"{path}: not a recording (a folder of images, a MOTChallenge folder or a "
                             f"rosbag2 folder)")
        return "images", path, truth
    return "video", path, truth


def _recording(spec: str, *, topic: str | None) -> Recording:
    path = Path(spec)
    if not path.exists():
        raise InputError(f"no such file or folder: {spec}")
    kind, frames, truth = _kind_and_frames(path)
    source = open_source(frames, topic=topic if kind == "bag" else None)
    try:
        count, fps = source.frame_count, source.fps
    finally:
        source.close()
    return Recording(id=recording_id(path), path=os.path.realpath(path), frames=os.path.realpath(frames),
                     kind=kind, truth=truth, frame_count=count, fps=fps,
                     topic=topic if kind == "bag" else None)


def discover(inputs, *, topic: str | None = None) -> tuple[list[Recording], dict[str, str], list[str]]:
    """The recordings ``inputs`` name, in order, each once.

    Parameters
    ----------
    inputs : sequence of path
        Recordings and list files (a list may not name another list).
    topic : str or None, keyword-only
        The image topic of the bags (default: each bag's only one).

    Returns
    -------
    recordings : list of Recording
    problems : dict of input -> reason
        Inputs that cannot be read (missing, not a recording, not decodable):
        the run lists them as failed and goes on with the rest.
    notes : list of str
        Inputs named more than once (each is processed once).
    """
    if isinstance(inputs, (str, os.PathLike)) or not hasattr(inputs, "__iter__"):
        raise TypeError(f"inputs must be a sequence of paths, got {type(inputs).__name__} {inputs!r}")
    specs: list[str] = []
    problems: dict[str, str] = {}
    for item in inputs:
        if not isinstance(item, (str, os.PathLike)):
            raise TypeError(f"inputs must hold paths, got {type(item).__name__} {item!r}")
        item = os.fspath(item)
        if _is_list(Path(item)):
            try:
                listed = read_list(item)
            except InputError as exc:
                problems[item] = str(exc)
                continue
            for entry in listed:
                if _is_list(Path(entry)):
                    problems[entry] = f"{entry}: a list may not name another list (in {item})"
                else:
                    specs.append(entry)
        else:
            specs.append(item)
    recordings: dict[str, Recording] = {}
    notes = []
    for spec in specs:
        if spec in problems:
            continue
        try:
            recording = _recording(spec, topic=topic)
        except (InputError, OSError) as exc:
            problems[spec] = str(exc) if isinstance(exc, InputError) else f"{spec}: {exc.strerror or exc}"
            continue
        if recording.id in recordings:
            notes.append(f"{spec} is named more than once; it is processed once")
            continue
        recordings[recording.id] = recording
    return list(recordings.values()), problems, notes
