"""Drawing what the detector sees: the annotated frame and the paper's Fig. 3 panels.

:func:`annotate` draws obstacle boxes (with track ids, times to contact and
motion labels where the preset tracks), the free space across the image and
the steering decision on a copy of the input frame. :func:`panels` lays out
six views of one frame. For the ``paper`` preset they are Kim & Do's Fig. 3:
(a) the scene, (b) the motion grey map, (c) the motion histogram with its
threshold, (d) the binary mask of fast blocks, (e) the mask's vertical
projection and (f) the detection. For presets with match confidence, (c)
shows the confident blocks, (d) the moving blocks and (e) each confident
block's departure from the fitted background motion.
"""

from __future__ import annotations

import cv2
import numpy as np

from .params import Params
from .result import Result
from .steering import Decision, Steering

__all__ = ["annotate", "panels", "panel_shape", "TILE_WIDTH"]

#: Default width of one panel tile in pixels.
TILE_WIDTH = 320

_RED = (40, 40, 230)
_GREEN = (60, 200, 60)
_YELLOW = (0, 215, 255)
_WHITE = (255, 255, 255)
_BLACK = (0, 0, 0)
_GREY = (150, 150, 150)
_FONT = cv2.FONT_HERSHEY_SIMPLEX

_DECISION_COLOUR = {
    Decision.STRAIGHT: _GREEN, Decision.LEFT: _YELLOW, Decision.RIGHT: _YELLOW, Decision.STOP: _RED,
}


def _bgr(frame: np.ndarray) -> np.ndarray:
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim not in (2, 3):
        raise TypeError(f"frame must be an (H, W) or (H, W, 3) uint8 array, got "
                        f"{getattr(frame, 'dtype', type(frame).__name__)} {getattr(frame, 'shape', '')}")
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.shape[2] != 3:
        raise ValueError(f"frame must have 3 channels (BGR), got shape {frame.shape}")
    return frame.copy()


def _label(image: np.ndarray, text: str, origin: tuple[int, int], *, scale: float, colour=_WHITE,
           thickness: int = 1) -> None:
    """Text on a dark box so it reads on any background; ``origin`` is the box's top-left."""
    (w, h), base = cv2.getTextSize(text, _FONT, scale, thickness)
    x, y = origin
    pad = max(2, int(round(3 * scale)))
    cv2.rectangle(image, (x, y), (x + w + 2 * pad, y + h + base + 2 * pad), _BLACK, -1)
    cv2.putText(image, text, (x + pad, y + pad + h), _FONT, scale, colour, thickness, cv2.LINE_AA)


def _check_frame_matches(frame: np.ndarray, result: Result) -> None:
    if not isinstance(result, Result):
        raise TypeError(f"result must be a bbme.Result, got {type(result).__name__}")
    if result.frame_shape and tuple(frame.shape[:2]) != tuple(result.frame_shape[:2]):
        raise ValueError(f"frame must have the result's size {result.frame_shape[:2]}, got {frame.shape[:2]}")


def _track_caption(track) -> str:
    parts = [f"#{track.track_id}"]
    if track.ttc_s is not None:
        parts.append(f"{track.ttc_s:.1f}s")
    elif track.ttc_frames is not None:
        parts.append(f"{track.ttc_frames:.0f}f")
    if track.motion:
        parts.append(track.motion)
    return " ".join(parts)


def annotate(frame: np.ndarray, result: Result, steering: Steering | None = None) -> np.ndarray:
    """The input frame with obstacle boxes and, if given, the free space and steering decision.

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) uint8
        The frame ``result`` was computed for.
    result : Result
        Its confirmed tracks are drawn with their id, time to contact and
        motion (``#3 1.2s approaching``), unconfirmed ones thin and grey;
        without tracks its obstacles are numbered by size.
    steering : Steering or None
        Drawn as a strip along the bottom (green free intervals, the target
        brighter, red blocked columns), an arrow and the decision's name;
        ``None`` draws the result's own decision where it has one.

    Returns
    -------
    (H, W, 3) uint8
        A new image; ``frame`` is not modified.
    """
    image = _bgr(frame)
    _check_frame_matches(image, result)
    height, width = image.shape[:2]
    unit = max(height, width) / 640.0
    thick = max(1, int(round(2 * unit)))
    if result.tracks:
        for track in result.tracks:
            ob = track.box
            if track.confirmed:
                cv2.rectangle(image, (ob.x0, ob.y0), (ob.x1 - 1, ob.y1 - 1), _RED, thick)
                _label(image, _track_caption(track), (max(ob.x0, 0), max(ob.y0, 0)), scale=0.45 * unit, colour=_RED)
            else:
                cv2.rectangle(image, (ob.x0, ob.y0), (ob.x1 - 1, ob.y1 - 1), _GREY, 1)
    else:
        for i, ob in enumerate(result.obstacles):
            cv2.rectangle(image, (ob.x0, ob.y0), (ob.x1 - 1, ob.y1 - 1), _RED, thick)
            _label(image, f"#{i + 1}", (ob.x0, ob.y0), scale=0.45 * unit, colour=_RED)
    steering = steering if steering is not None else result.steering
    if steering is not None:
        _draw_steering(image, steering, unit)
    _label(image, f"frame {result.frame_index}  threshold {result.threshold}  {len(result.obstacles)} obstacle(s)",
           (0, height - max(14, int(40 * unit))), scale=0.4 * unit)
    return image


def _draw_steering(image: np.ndarray, steering: Steering, unit: float) -> None:
    height, width = image.shape[:2]
    if steering.frame_width != width:
        raise ValueError(f"steering must be for a frame of width {width}, got frame_width={steering.frame_width}")
    strip = max(4, int(round(12 * unit)))
    top = height - strip
    overlay = image.copy()
    cv2.rectangle(overlay, (0, top), (width - 1, height - 1), _RED, -1)
    for x0, x1 in steering.free:
        cv2.rectangle(overlay, (x0, top), (x1 - 1, height - 1), (40, 120, 40), -1)
    if steering.target is not None:
        x0, x1 = steering.target
        cv2.rectangle(overlay, (x0, top), (x1 - 1, height - 1), _GREEN, -1)
    image[top:] = cv2.addWeighted(overlay[top:], 0.7, image[top:], 0.3, 0)

    colour = _DECISION_COLOUR[steering.decision]
    cx, cy = width // 2, int(round(34 * unit))
    length = int(round(40 * unit))
    thick = max(2, int(round(4 * unit)))
    if steering.decision == Decision.STOP:
        cv2.line(image, (cx - length // 2, cy - length // 2), (cx + length // 2, cy + length // 2), colour, thick)
        cv2.line(image, (cx - length // 2, cy + length // 2), (cx + length // 2, cy - length // 2), colour, thick)
    else:
        dx = {Decision.LEFT: -length, Decision.RIGHT: length, Decision.STRAIGHT: 0}[steering.decision]
        dy = -length if steering.decision == Decision.STRAIGHT else 0
        start = (cx, cy + length // 2) if dy else (cx - dx // 2, cy)
        end = (start[0] + dx, start[1] + dy)
        cv2.arrowedLine(image, start, end, colour, thick, cv2.LINE_AA, tipLength=0.35)
    text, scale, weight = steering.decision.value.upper(), 0.7 * unit, max(1, int(round(2 * unit)))
    (text_w, _), _ = cv2.getTextSize(text, _FONT, scale, weight)
    pad = max(2, int(round(3 * scale)))
    _label(image, text, (max(0, width - text_w - 2 * pad), 0), scale=scale, colour=colour, thickness=weight)


def panel_shape(frame_shape: tuple[int, ...], tile_width: int = TILE_WIDTH) -> tuple[int, int, int]:
    """Shape (height, width, 3) of :func:`panels`' image for frames of ``frame_shape``.

    Tiles keep the frame's aspect ratio; sizes are even, as video encoders like.
    """
    height, width = int(frame_shape[0]), int(frame_shape[1])
    tile_w = 2 * max(1, int(tile_width) // 2)
    tile_h = 2 * max(1, int(round(height * tile_w / width / 2)))
    return (2 * tile_h, 3 * tile_w, 3)


def _grid_to_frame(grid: np.ndarray, frame_hw: tuple[int, int], cell: int) -> np.ndarray:
    """Paint each block's value over the input pixels it covers; pixels beyond the grid stay 0."""
    out = np.zeros(frame_hw, dtype=grid.dtype)
    gh, gw = grid.shape
    painted = np.repeat(np.repeat(grid, cell, axis=0), cell, axis=1)
    h, w = min(gh * cell, frame_hw[0]), min(gw * cell, frame_hw[1])
    out[:h, :w] = painted[:h, :w]
    return out


def _tile(image: np.ndarray, size: tuple[int, int], caption: str, *, nearest: bool = False) -> np.ndarray:
    tile_w, tile_h = size
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
    out = cv2.resize(_bgr(image), (tile_w, tile_h), interpolation=interp)
    _label(out, caption, (0, 0), scale=0.4)
    return out


def _histogram_tile(hist: np.ndarray, threshold: int, size: tuple[int, int]) -> np.ndarray:
    tile_w, tile_h = size
    out = np.full((tile_h, tile_w, 3), 255, np.uint8)
    bins = len(hist)
    left, right, top, bottom = 8, tile_w - 8, 34, tile_h - 18
    peak = max(int(hist.max()), 1)
    bar = (right - left) / bins
    for m, count in enumerate(hist):
        x0 = int(round(left + m * bar))
        x1 = max(x0 + 1, int(round(left + (m + 1) * bar)) - 1)
        # Non-empty bins get at least one pixel so the tail beyond the peak stays visible.
        h = int(round((bottom - top) * int(count) / peak))
        if count > 0:
            h = max(h, 1)
        colour = _RED if m == threshold else ((60, 60, 60) if m < threshold else (200, 120, 30))
        cv2.rectangle(out, (x0, bottom - h), (x1, bottom), colour, -1)
    tx = int(round(left + (threshold + 0.5) * bar))
    cv2.line(out, (tx, top - 4), (tx, bottom), _RED, 1)
    cv2.line(out, (left, bottom), (right, bottom), _BLACK, 1)
    cv2.putText(out, "0", (left, tile_h - 5), _FONT, 0.35, _BLACK, 1, cv2.LINE_AA)
    (w, _), _ = cv2.getTextSize(str(bins - 1), _FONT, 0.35, 1)
    cv2.putText(out, str(bins - 1), (right - w, tile_h - 5), _FONT, 0.35, _BLACK, 1, cv2.LINE_AA)
    text = f"threshold = peak = {threshold}"
    (text_w, _), _ = cv2.getTextSize(text, _FONT, 0.35, 1)
    # On the side away from the peak, where the bars are short.
    text_x = right - text_w if threshold < bins / 2 else left
    cv2.putText(out, text, (text_x, top + 4), _FONT, 0.35, _RED, 1, cv2.LINE_AA)
    _label(out, "(c) histogram of |motion|", (0, 0), scale=0.4)
    return out


def _projection_tile(projection: np.ndarray, grid_height: int, min_column_blocks: int,
                     frame_width: int, cell: int, size: tuple[int, int]) -> np.ndarray:
    tile_w, tile_h = size
    out = np.full((tile_h, tile_w, 3), 255, np.uint8)
    top, bottom = 24, tile_h - 4
    sx = tile_w / frame_width
    span = max(grid_height, 1)
    for c, count in enumerate(projection):
        x0 = int(round(c * cell * sx))
        x1 = max(x0, int(round((c + 1) * cell * sx)) - 1)
        h = int(round((bottom - top) * int(count) / span))
        colour = _RED if count >= min_column_blocks else _GREY
        if h > 0:
            cv2.rectangle(out, (x0, bottom - h), (x1, bottom), colour, -1)
    y = int(round(bottom - (bottom - top) * min_column_blocks / span))
    for x in range(0, tile_w, 8):  # dashed: the column threshold, min_column_blocks
        cv2.line(out, (x, y), (min(x + 4, tile_w - 1), y), _BLACK, 1)
    _label(out, f"(e) projection (>= {min_column_blocks} blocks)", (0, 0), scale=0.4)
    return out


def panels(frame: np.ndarray, result: Result, params: Params, steering: Steering | None = None, *,
           tile_width: int = TILE_WIDTH) -> np.ndarray:
    """The paper's Fig. 3 view of one frame: six tiles in two rows of three.

    Parameters
    ----------
    frame : (H, W) or (H, W, 3) uint8
        The frame ``result`` was computed for.
    result : Result
        From a detector made with ``maps=True`` (the motion image and the
        mask are drawn).
    params : Params
        The detector's settings (block size and scale place the blocks over
        the frame; ``min_column_blocks`` is marked on the projection).
    steering : Steering or None
        Drawn on the detection tile.
    tile_width : int
        Width of each tile in pixels.

    Returns
    -------
    (2 * tile_height, 3 * tile_width, 3) uint8
        See :func:`panel_shape`. Top row: (a) scene, (b) motion grey map
        ``|motion| * 255 // R`` (brighter is faster), (c) histogram with the
        threshold in red. Bottom row: (d) binary mask, (e) vertical
        projection with the ``min_column_blocks`` line, (f) detection.
    """
    image = _bgr(frame)
    _check_frame_matches(image, result)
    if not isinstance(params, Params):
        raise TypeError(f"params must be a bbme.Params, got {type(params).__name__}")
    if result.motion_image is None or result.mask is None:
        raise ValueError("result must carry its maps (motion_image, mask): make the detector with maps=True")
    height, width = image.shape[:2]
    shape = panel_shape(image.shape, tile_width)
    tile = (shape[1] // 3, shape[0] // 2)
    geometry = params.geometry(image.shape)
    cell = geometry.block_size * geometry.scale
    motion_map = _grid_to_frame(result.motion_image, (height, width), cell)
    mask_map = _grid_to_frame(result.mask.astype(np.uint8) * 255, (height, width), cell)
    if result.valid is None:
        middle_top = _histogram_tile(np.asarray(result.histogram), int(result.threshold), tile)
        mask_caption = "(d) binary mask"
        middle_bottom = _projection_tile(np.asarray(result.projection), result.mask.shape[0],
                                         params.min_column_blocks, width, cell, tile)
    else:
        valid_map = _grid_to_frame(result.valid.astype(np.uint8) * 255, (height, width), cell)
        middle_top = _tile(valid_map, tile, "(c) confident blocks", nearest=True)
        mask_caption = "(d) moving blocks"
        middle_bottom = _tile(_departure_image(result, (height, width), cell), tile,
                              "(e) motion - background", nearest=True)
    row_top = np.hstack([
        _tile(image, tile, "(a) scene"),
        _tile(motion_map, tile, "(b) motion grey map", nearest=True),
        middle_top,
    ])
    row_bottom = np.hstack([
        _tile(mask_map, tile, mask_caption, nearest=True),
        middle_bottom,
        _tile(annotate(image, result, steering), tile, "(f) detection"),
    ])
    return np.vstack([row_top, row_bottom])


#: Pixels of departure from the background at which the departure image saturates.
DEPARTURE_FULL_SCALE = 4.0


def _departure_image(result: Result, frame_hw: tuple[int, int], cell: int) -> np.ndarray:
    """Confident blocks coloured by ``motion - background``: blue slower (leftward), red faster; others black."""
    grid = np.zeros(result.valid.shape + (3,), np.uint8)
    if result.background is not None:
        departure = np.clip((result.motion - result.background.field) / DEPARTURE_FULL_SCALE, -1.0, 1.0)
        level = (np.abs(departure) * 255).astype(np.uint8)
        grid[..., 2] = np.where(departure > 0, level, 0)   # red: moving right of the background
        grid[..., 0] = np.where(departure < 0, level, 0)   # blue: moving left of it
        grid[..., 1] = np.where(result.valid, 40, 0)       # confident blocks a dark green, so they show
        grid[~result.valid] = 0
    out = np.zeros(frame_hw + (3,), np.uint8)
    painted = np.repeat(np.repeat(grid, cell, axis=0), cell, axis=1)
    h, w = min(painted.shape[0], frame_hw[0]), min(painted.shape[1], frame_hw[1])
    out[:h, :w] = painted[:h, :w]
    return out
