"""A sequence with ground truth: frames, and the true boxes of the moving objects in each frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterator, Mapping, Sequence as SequenceOf

import numpy as np

__all__ = ["LABELS", "TruthBox", "Sequence"]

#: How a moving object moves relative to the camera; "" where unknown.
LABELS = ("approaching", "crossing", "receding", "followed", "")


@dataclass(frozen=True)
class TruthBox:
    """One moving object in one frame: a box in input-frame pixels, ``x1`` and ``y1`` exclusive.

    ``track_id`` names the object across frames; ``label`` is one of :data:`LABELS`.
    """

    track_id: int
    x0: int
    y0: int
    x1: int
    y1: int
    label: str = ""

    def __post_init__(self) -> None:
        if self.label not in LABELS:
            raise ValueError(f"label must be one of {LABELS}, got {self.label!r}")
        if not (self.x1 > self.x0 and self.y1 > self.y0):
            raise ValueError(f"a box needs x1 > x0 and y1 > y0, got ({self.x0}, {self.y0}, {self.x1}, {self.y1})")

    @property
    def width(self) -> int:
        return self.x1 - self.x0

    @property
    def center_x(self) -> float:
        return (self.x0 + self.x1) / 2


@dataclass
class Sequence:
    """Frames with ground truth.

    Parameters
    ----------
    name : str
        Unique name, used in reports and file names.
    frames : callable
        Returns a fresh iterator over the frames, (H, W, 3) BGR uint8, in order.
    frame_count : int
    fps : float
        Frame rate, for decision changes per second and times to contact in seconds.
    truth : mapping of frame index -> list of TruthBox
        Frames absent from the mapping have no moving object.
    kind : str
        ``"generated"`` or ``"real"``.
    camera : str
        How the camera moves (``"static"``, ``"pan"``, ``"forward"``, ...), for grouping results.
    info : dict
        Anything else worth reporting (source, licence, scene parameters).
    """

    name: str
    frames: Callable[[], Iterator[np.ndarray]]
    frame_count: int
    fps: float
    truth: Mapping[int, SequenceOf[TruthBox]]
    kind: str = "generated"
    camera: str = ""
    info: dict = field(default_factory=dict)

    def boxes(self, index: int) -> list[TruthBox]:
        """The true boxes of frame ``index`` (empty when nothing moves there)."""
        return list(self.truth.get(index, ()))
