"""The catalogue of annotated real clips that ``bbme evaluate --all`` runs where the data folder is present.

The clips are third-party recordings (``README.md`` of the data folder gives
each one's origin and licence; several are for non-commercial research
only) and are never part of the package: the folder is named by
``--data DIR``, else by the ``BBME_DATA`` environment variable.

Frame rates: DAVIS records at 24 fps. OTB publishes no frame rate; Crossing
is taken at **30 fps**, the rate of the ordinary video cameras OTB's
sequences come from (there the walker crosses at about 0.15 body widths a
frame, 1.8 m/s for a 0.4 m wide person at 30 fps, a brisk walk; 25 fps would
give 1.5 m/s). Only the per-second numbers (decision changes per second)
depend on it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from .groundtruth import GroundTruthError
from .recordings import load_davis, load_otb
from .sequence import Sequence

__all__ = ["RealClip", "CATALOGUE", "DATA_ENVIRONMENT", "data_folder", "present_clips", "real_sequences"]

#: The environment variable naming the data folder when ``--data`` does not.
DATA_ENVIRONMENT = "BBME_DATA"

_DAVIS_SOURCE = "DAVIS 2016 (Perazzi et al., CVPR 2016), via github.com/xmican10/KNN-project @63a86c45"
_DAVIS_LICENCE = "CC BY-NC 4.0 (davis2016/README_DAVIS.md)"


@dataclass(frozen=True)
class RealClip:
    """One annotated clip of the data folder.

    ``path`` is relative to the data folder: the DAVIS root for ``format
    "davis"`` (the clip is ``name`` in it), the sequence folder for ``"otb"``.
    ``label`` is the motion label of its one annotated object.
    """

    name: str
    format: str
    path: str
    camera: str
    label: str
    fps: float
    what: str
    source: str
    licence: str

    def info(self) -> dict:
        return {"source": self.source, "licence": self.licence, "what": self.what}


def _davis(name: str, camera: str, label: str, what: str) -> RealClip:
    return RealClip(name, "davis", "davis2016", camera, label, 24.0, what, _DAVIS_SOURCE, _DAVIS_LICENCE)


#: The clips, in the order they are run.
CATALOGUE: tuple[RealClip, ...] = (
    _davis("lucia", "follow", "followed", "a person walking sideways, the hand-held camera following her"),
    _davis("hike", "follow", "followed", "a person walking sideways, the hand-held camera following"),
    _davis("rollerblade", "pan", "crossing", "a skater crossing left to right"),
    _davis("scooter-black", "follow", "approaching",
           "a scooter rider crossing fast and turning toward the camera, which pans to follow"),
    _davis("dance-jump", "follow", "followed", "a dancer; other dancers move and are not annotated"),
    _davis("car-shadow", "pan", "receding", "a car driving away"),
    _davis("dog", "follow", "followed", "a dog running, the camera following it"),
    RealClip("Crossing", "otb", "opentracker/Crossing", "static", "crossing", 30.0,
             "a pedestrian crossing sideways in front of a static camera",
             'OTB "Crossing" (Wu et al.), via github.com/rockkingjy/OpenTracker @21e664db', "GPL-3.0 (repository)"),
)


def data_folder(explicit=None) -> Path | None:
    """The data folder: ``explicit`` if given, else ``$BBME_DATA`` if set, else None.

    Raises
    ------
    ValueError
        When the folder named is not a folder.
    """
    if explicit is not None:
        where, path = "data", Path(explicit)
    elif os.environ.get(DATA_ENVIRONMENT):
        where, path = DATA_ENVIRONMENT, Path(os.environ[DATA_ENVIRONMENT])
    else:
        return None
    if not path.is_dir():
        raise ValueError(f"{where} must name a folder, got {str(path)!r} (not a folder)")
    return path


#: format -> how a clip of it is loaded from the data folder.
_LOADERS = {
    "davis": lambda clip, data: load_davis(data / clip.path, clip.name, fps=clip.fps, label=clip.label,
                                           kind="real", camera=clip.camera, info=clip.info()),
    "otb": lambda clip, data: load_otb(data / clip.path, name=clip.name, fps=clip.fps, label=clip.label,
                                       kind="real", camera=clip.camera, info=clip.info()),
}


#: format -> the files a clip of it needs in the data folder.
_NEEDS = {
    "davis": lambda clip, data: [data / clip.path / part / "480p" / clip.name for part in ("JPEGImages", "Annotations")],
    "otb": lambda clip, data: [data / clip.path / "img", data / clip.path / "groundtruth_rect.txt"],
}


def present_clips(data) -> list[str]:
    """Names of the catalogue's clips whose files are in the data folder ``data``, in catalogue order."""
    data = Path(data)
    return [clip.name for clip in CATALOGUE if all(p.exists() for p in _NEEDS[clip.format](clip, data))]


def real_sequences(data, *, names=None) -> list[Sequence]:
    """The catalogue's clips found in the data folder ``data``.

    Parameters
    ----------
    data : path-like
        The data folder (``README.md`` there describes it).
    names : sequence of str or None
        Only these clips (default: all of :data:`CATALOGUE`).

    Raises
    ------
    GroundTruthError
        When a clip is missing or its files are malformed.
    """
    data = Path(data)
    known = {clip.name: clip for clip in CATALOGUE}
    if names is None:
        names = list(known)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"names must be clips of the catalogue {list(known)}, got {unknown}")
    sequences = []
    for name in names:
        try:
            clip = known[name]
            sequences.append(_LOADERS[clip.format](clip, data))
        except GroundTruthError as exc:
            raise GroundTruthError(f"real clip {name!r} in {data}: {exc}") from None
    return sequences
