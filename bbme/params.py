"""Detector parameters, frame geometry and input validation.

Everything here runs before any kernel: a bad parameter or frame raises
``TypeError`` or ``ValueError`` naming the parameter, what was expected and
what was received, and nothing on a device is touched.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np

__all__ = ["Params", "Geometry", "AUTO_SCALE", "PROCESSED_WIDTH", "auto_scale", "check_int", "check_frame",
           "check_grey"]

# SAD of one block must fit int32: 255 * S * S < 2**31.
MAX_BLOCK_SIZE = 2048
MAX_SEARCH_RANGE = 4096
MAX_SCALE = 64
MAX_VERTICAL_RANGE = 64
#: ``scale=AUTO_SCALE``: the scale is chosen from the frame's width (:func:`auto_scale`).
AUTO_SCALE = 0
#: The processed width the pixel settings are made for: the paper's 640 x 480 camera at scale 2. Block
#: size, search range and the default preset's pixel thresholds then mean about the same angles of view
#: whatever the camera's resolution, and no camera is processed more coarsely than the paper's.
PROCESSED_WIDTH = 320


def check_int(name: str, value, *, minimum: int, maximum: int | None = None) -> int:
    """Return ``value`` as an ``int`` or raise naming ``name``.

    Booleans and floats (even ``8.0``) are rejected with ``TypeError``; out of
    range values with ``ValueError``.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(
            f"{name} must be an integer, got {type(value).__name__} {value!r}"
        )
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {value}")
    return value


def auto_scale(width: int) -> int:
    """The largest integer downscale that keeps a frame ``width`` pixels wide at least :data:`PROCESSED_WIDTH` wide.

    640 -> 2 (the paper's setting), 854 -> 2, 1280 -> 4, 1920 -> 6; 1 below 640 pixels.
    """
    return max(1, int(width) // PROCESSED_WIDTH)


@dataclass(frozen=True)
class Params:
    """The detector's settings, validated on construction.

    Parameters
    ----------
    block_size : int
        Side S of the square blocks, in processed pixels (default 8).
    search_range : int
        R: horizontal offsets -R..R are searched (default 16). 0 is allowed:
        every motion is then 0.
    scale : int
        Integer downscale factor applied before matching; :data:`AUTO_SCALE`
        (0, the default) chooses it from the frame's width
        (:func:`auto_scale`: the largest that keeps 320 processed pixels
        across, 2 for the paper's 640x480 -> 320x240, 1 below 640 pixels).
    min_column_blocks : int
        A block column is part of an obstacle when at least this many of its
        blocks are masked (default 3: a person close enough to matter spans
        several block rows, a stray mismatch does not).
    """

    block_size: int = 8
    search_range: int = 16
    scale: int = AUTO_SCALE
    min_column_blocks: int = 3

    def __post_init__(self) -> None:
        object.__setattr__(self, "block_size", check_int("block_size", self.block_size, minimum=1, maximum=MAX_BLOCK_SIZE))
        object.__setattr__(self, "search_range", check_int("search_range", self.search_range, minimum=0, maximum=MAX_SEARCH_RANGE))
        object.__setattr__(self, "scale", check_int("scale", self.scale, minimum=0, maximum=MAX_SCALE))
        object.__setattr__(self, "min_column_blocks", check_int("min_column_blocks", self.min_column_blocks, minimum=1))

    def geometry(self, frame_shape: tuple[int, ...], *, vertical_range: int = 0) -> "Geometry":
        """The geometry of frames of ``frame_shape`` (H, W) or (H, W, 3).

        ``vertical_range`` is the largest shift of the vertical registration
        (``docs/ALGORITHM.md`` step 3b), in processed rows; 0 leaves it out.
        """
        vertical_range = check_int("vertical_range", vertical_range, minimum=0, maximum=MAX_VERTICAL_RANGE)
        height, width = int(frame_shape[0]), int(frame_shape[1])
        channels = 1 if len(frame_shape) == 2 else int(frame_shape[2])
        scale = self.scale or auto_scale(width)
        proc_h, proc_w = height // scale, width // scale
        s = self.block_size
        if proc_h < s or proc_w < s:
            raise ValueError(
                f"frame must hold at least one {s}x{s} block after downscaling by "
                f"scale={scale} (at least {s * scale}x{s * scale} pixels, "
                f"height x width), got {height}x{width}"
            )
        return Geometry(
            height=height, width=width, channels=channels, scale=scale,
            proc_height=proc_h, proc_width=proc_w, block_size=s,
            search_range=self.search_range, grid_height=proc_h // s, grid_width=proc_w // s,
            vertical_range=vertical_range,
        )


@dataclass(frozen=True)
class Geometry:
    """Sizes of one stream's frames at every stage of the pipeline.

    ``height x width x channels`` is the input frame; ``proc_height x
    proc_width`` the grey frame after downscaling by ``scale`` (cropped to a
    multiple of it); ``grid_height x grid_width`` the block grid, which drops a
    partial block at the right or bottom edge. ``vertical_range`` is the
    largest shift of the vertical registration of the previous frame before
    the search (step 3b; 0: none).
    """

    height: int
    width: int
    channels: int
    scale: int
    proc_height: int
    proc_width: int
    block_size: int
    search_range: int
    grid_height: int
    grid_width: int
    vertical_range: int = 0

    @property
    def frame_shape(self) -> tuple[int, ...]:
        return (self.height, self.width) if self.channels == 1 else (self.height, self.width, self.channels)

    @property
    def grid_shape(self) -> tuple[int, int]:
        return (self.grid_height, self.grid_width)

    @property
    def searched_rows(self) -> int:
        """Processed rows the block search reads: ``grid_height * block_size``."""
        return self.grid_height * self.block_size

    @property
    def shifts(self) -> int:
        """Vertical shifts the registration weighs: ``2 * vertical_range + 1``."""
        return 2 * self.vertical_range + 1

    @property
    def bins(self) -> int:
        """Number of histogram bins: magnitudes 0..R."""
        return self.search_range + 1


def check_frame(frame, name: str = "frame") -> np.ndarray:
    """Validate one input frame and return it C-contiguous.

    Accepted: a ``uint8`` array of shape (H, W) (grey) or (H, W, 3) (BGR).
    """
    if not isinstance(frame, np.ndarray):
        raise TypeError(f"{name} must be a numpy.ndarray of uint8, got {type(frame).__name__}")
    if frame.dtype != np.uint8:
        if frame.dtype.kind in "fc" and frame.size and not np.all(np.isfinite(frame)):
            raise ValueError(
                f"{name} must be a uint8 image; got {frame.dtype} containing NaN or "
                f"infinite values"
            )
        raise TypeError(f"{name} must have dtype uint8, got {frame.dtype}")
    if frame.ndim == 2:
        pass
    elif frame.ndim == 3:
        if frame.shape[2] != 3:
            raise ValueError(
                f"{name} must have 3 channels (BGR) when 3-dimensional, got shape {frame.shape}"
            )
    else:
        raise ValueError(
            f"{name} must be 2-dimensional (H, W) grey or 3-dimensional (H, W, 3) BGR, "
            f"got {frame.ndim} dimensions with shape {frame.shape}"
        )
    return np.ascontiguousarray(frame)


def check_grey(frame, name: str) -> np.ndarray:
    """Validate a grey (H, W) uint8 frame."""
    frame = check_frame(frame, name)
    if frame.ndim != 2:
        raise ValueError(f"{name} must be a grey (H, W) frame, got shape {frame.shape}")
    return frame
