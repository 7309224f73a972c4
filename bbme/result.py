"""What the detector returns for each frame."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # steering imports this module
    from .steering import Steering

__all__ = ["Obstacle", "StepOutputs", "Result"]


@dataclass(frozen=True)
class Obstacle:
    """One detected moving obstacle: a box in input-frame pixels.

    ``x1`` and ``y1`` are exclusive. ``blocks`` is the number of masked blocks
    in the obstacle's block columns.
    """

    x0: int
    y0: int
    x1: int
    y1: int
    blocks: int = 0

    @property
    def width(self) -> int:
        return self.x1 - self.x0

    @property
    def height(self) -> int:
        return self.y1 - self.y0

    @property
    def area(self) -> int:
        return self.width * self.height

    @property
    def center_x(self) -> float:
        return (self.x0 + self.x1) / 2

    def as_dict(self) -> dict:
        return {"x0": self.x0, "y0": self.y0, "x1": self.x1, "y1": self.y1, "blocks": self.blocks}


@dataclass
class StepOutputs:
    """What a backend's stream hands back for one frame of one stream.

    The small results always come back; the grid-shaped maps only when asked
    for (otherwise ``None``).

    Attributes
    ----------
    histogram : (R + 1,) int32
    threshold : int
    projection, column_top, column_bottom : (grid_width,) int32
    motion, cost : (grid_height, grid_width) int32, or None
    mask : (grid_height, grid_width) bool, or None
    motion_image : (grid_height, grid_width) uint8, or None
    second, texture, vertical_texture : (grid_height, grid_width) int32, or None
        The match-confidence outputs (steps 4b and 4c), from confidence streams only.
    """

    histogram: np.ndarray
    threshold: int
    projection: np.ndarray
    column_top: np.ndarray
    column_bottom: np.ndarray
    motion: np.ndarray | None = None
    cost: np.ndarray | None = None
    mask: np.ndarray | None = None
    motion_image: np.ndarray | None = None
    second: np.ndarray | None = None
    texture: np.ndarray | None = None
    vertical_texture: np.ndarray | None = None


@dataclass
class Result:
    """The detector's findings for one frame (compared with the frame before it).

    Attributes
    ----------
    frame_index : int
        Index of this frame in the stream (the first frame is 0 and yields no
        result, so results start at 1).
    motion : (grid_height, grid_width) int32 or None
        Per block, how far its content moved since the previous frame, in
        processed pixels, positive to the right. ``None`` when the detector
        was made with ``maps=False``; likewise ``cost``, ``mask`` and
        ``motion_image``.
    cost : (grid_height, grid_width) int32 or None
        SAD of each block's best match.
    mask : (grid_height, grid_width) bool or None
        Blocks moving faster than the threshold.
    motion_image : (grid_height, grid_width) uint8 or None
        ``|motion| * 255 // R``, the paper's disparity map (Fig. 3(b)).
    histogram : (R + 1,) int32
        Number of blocks of each motion magnitude.
    threshold : int
        The histogram's peak bin; blocks with a larger magnitude are masked.
    projection : (grid_width,) int32
        Masked blocks per block column.
    obstacles : list of Obstacle
        What the preset reports, largest area first: the frame's own
        obstacles (``paper``), or the boxes of the confirmed tracks (presets
        that track).
    backend, variant : str
        What computed it.
    steering : Steering or None
        The preset's steering decision for this frame (held by hysteresis
        where the preset smooths it).
    detections : list of Obstacle
        This frame's own obstacles, before tracking (equal to ``obstacles``
        for presets that do not track).
    tracks : list of Track
        The live tracks (confirmed or not), for presets that track; else empty.
    valid : (grid_height, grid_width) bool or None
        Confident blocks (presets with match confidence, ``maps=True``).
    second, texture, vertical_texture : (grid_height, grid_width) int32 or None
        Runner-up cost and horizontal and vertical texture of each block (presets with match
        confidence, ``maps=True``).
    background : BackgroundModel or None
        The fitted background motion (presets that fit one); ``None`` also
        when too few blocks were confident to fit it.
    frame_gap : int
        Frames between the two frames compared: ``motion`` is the motion
        from frame ``frame_index - frame_gap`` (frame 0 while the stream
        starts) to this one (see the preset's ``baseline_s``).
    """

    frame_index: int
    histogram: np.ndarray
    threshold: int
    projection: np.ndarray
    obstacles: list[Obstacle]
    backend: str
    variant: str
    frame_shape: tuple[int, ...] = ()
    motion: np.ndarray | None = None
    cost: np.ndarray | None = None
    mask: np.ndarray | None = None
    motion_image: np.ndarray | None = None
    column_top: np.ndarray | None = field(default=None, repr=False)
    column_bottom: np.ndarray | None = field(default=None, repr=False)
    steering: "Steering | None" = None
    detections: list[Obstacle] = field(default_factory=list)
    tracks: list = field(default_factory=list)
    valid: np.ndarray | None = None
    second: np.ndarray | None = None
    texture: np.ndarray | None = None
    vertical_texture: np.ndarray | None = None
    background: object | None = None
    frame_gap: int = 1

    @property
    def frame_width(self) -> int:
        return int(self.frame_shape[1])

    @property
    def frame_height(self) -> int:
        return int(self.frame_shape[0])
