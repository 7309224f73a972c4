"""A timeline picture per sequence: truth against detections, frame by frame, read at a glance.

Time runs left to right, one column per frame. Each configuration has a
band whose vertical axis is the image's x axis (left edge at the top): the
true boxes' horizontal extents are filled, green where a reported obstacle
matches them and red where none does; the reported boxes are drawn over
them, tinted and edged, blue where they match a true box and orange where
they match none (false alarms). Below the bands, strips give the steering
decision per frame: the true one first, then each configuration's. Frame 0
has no result and is hatched grey. Drawn with OpenCV.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import cv2
import numpy as np

from .metrics import match_frame

__all__ = ["LAYOUT", "COLOURS", "DECISION_COLOURS", "timeline_size", "draw_timeline", "write_timelines"]

#: Sizes in pixels: margins, the band of a configuration, a decision strip, the axis and the legend.
LAYOUT = {"left": 190, "right": 24, "title": 44, "band": 120, "gap": 10, "strip": 14, "strip_gap": 3,
          "axis": 34, "legend": 44, "max_plot": 1600, "max_column": 8, "min_width": 960}

#: BGR colours of the band's marks.
COLOURS = {
    "truth_matched": (70, 170, 60), "truth_missed": (60, 60, 220),
    "reported_matched": (200, 110, 20), "reported_false": (0, 140, 255),
    "background": (255, 255, 255), "no_result": (215, 215, 215), "frame": (120, 120, 120), "text": (30, 30, 30),
}
#: BGR colour of each steering decision in the strips.
DECISION_COLOURS = {"straight": (205, 205, 205), "left": (215, 150, 50), "right": (60, 180, 230),
                    "stop": (50, 50, 200)}

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def _column_width(frames: int) -> int:
    return max(1, min(LAYOUT["max_column"], LAYOUT["max_plot"] // frames))


def timeline_size(frames: int, configurations: int) -> tuple[int, int]:
    """``(height, width)`` of the picture of a sequence of ``frames`` frames and ``configurations`` bands."""
    L = LAYOUT
    width = max(L["min_width"], L["left"] + frames * _column_width(frames) + L["right"])
    height = (L["title"] + configurations * (L["band"] + L["gap"])
              + (configurations + 1) * (L["strip"] + L["strip_gap"]) + L["gap"] + L["axis"] + L["legend"])
    return height, width


def _text(image, text, x, y, *, scale=0.42, colour=COLOURS["text"], thickness=1):
    cv2.putText(image, text, (int(x), int(y)), _FONT, scale, colour, thickness, cv2.LINE_AA)


def _tick_step(frames: int, column: int) -> int:
    for step in (1, 2, 5, 10, 20, 25, 50, 100, 200, 250, 500, 1000, 2000, 5000, 10000):
        if step * column >= 60:
            return step
    return 10000


def _band(image, top, run, frame_count, frame_width, column, min_iou):
    L = LAYOUT
    left, height = L["left"], L["band"]
    plot = image[top:top + height, left:left + frame_count * column]
    plot[:] = COLOURS["background"]
    plot[:, :column] = COLOURS["no_result"]
    plot[::4, :column] = COLOURS["frame"]

    def rows(box):
        y0 = int(np.floor(box.x0 / frame_width * height))
        y1 = int(np.ceil(box.x1 / frame_width * height))
        return max(0, y0), min(height, max(y1, y0 + 1))

    for record in run.records:
        pairs = match_frame(record.truth, record.reported, min_iou=min_iou)
        matched_truth = {i for i, _, _ in pairs}
        matched_reported = {j for _, j, _ in pairs}
        x0, x1 = record.frame * column, (record.frame + 1) * column
        for i, box in enumerate(record.truth):
            y0, y1 = rows(box)
            plot[y0:y1, x0:x1] = COLOURS["truth_matched" if i in matched_truth else "truth_missed"]
        for j, box in enumerate(record.reported):
            y0, y1 = rows(box)
            colour = np.array(COLOURS["reported_matched" if j in matched_reported else "reported_false"], np.float32)
            cell = plot[y0:y1, x0:x1]
            cell[:] = (0.55 * cell + 0.45 * colour).astype(np.uint8)
            cell[:2] = colour.astype(np.uint8)
            cell[-2:] = colour.astype(np.uint8)
    cv2.rectangle(image, (left - 1, top - 1), (left + frame_count * column, top + height), COLOURS["frame"], 1)


def _strip(image, top, decisions, column, label):
    L = LAYOUT
    for frame, decision in decisions:
        x0 = L["left"] + frame * column
        image[top:top + L["strip"], x0:x0 + column] = DECISION_COLOURS.get(decision, (0, 0, 0))
    _text(image, label, 8, top + L["strip"] - 3, scale=0.38)


def _rate(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def _legend(image, top):
    items = [("truth, detected", COLOURS["truth_matched"]), ("truth, missed", COLOURS["truth_missed"]),
             ("reported, matches truth", COLOURS["reported_matched"]),
             ("reported, false alarm", COLOURS["reported_false"])]
    items += [(f"decision: {d}", c) for d, c in DECISION_COLOURS.items()]
    x, y = 8, top + 14
    for text, colour in items:
        width = 16 + cv2.getTextSize(text, _FONT, 0.38, 1)[0][0] + 18
        if x + width > image.shape[1]:
            x, y = 8, y + 18
        cv2.rectangle(image, (x, y - 10), (x + 12, y + 1), colour, -1)
        _text(image, text, x + 16, y, scale=0.38)
        x += width


def draw_timeline(evaluation, sequence: str) -> np.ndarray:
    """The timeline of ``sequence`` over every configuration that ran on it.

    Returns
    -------
    (height, width, 3) uint8
        BGR; the size is :func:`timeline_size` of the sequence's frames and configurations.
    """
    if sequence not in evaluation.sequences:
        raise ValueError(f"sequence must be one of {list(evaluation.sequences)}, got {sequence!r}")
    info = evaluation.sequences[sequence]
    runs = [r for r in evaluation.runs if r.sequence == sequence]
    frames = info["frame_count"]
    column = _column_width(frames)
    L = LAYOUT
    image = np.full((*timeline_size(frames, len(runs)), 3), 250, np.uint8)
    frame_width = runs[0].frame_width if runs else 1
    _text(image, f"{sequence}: {info['kind']}, camera {info['camera'] or 'unknown'}, {frames} frames at "
                 f"{info['fps']:g} fps, image width {frame_width} px", 8, 26, scale=0.55, thickness=1)
    top = L["title"]
    for run in runs:
        _band(image, top, run, frames, frame_width, column, evaluation.settings["min_iou"])
        m = run.metrics
        _text(image, run.configuration, 8, top + 16, scale=0.5, thickness=1)
        _text(image, f"recall {_rate(m['recall'])}", 8, top + 36, scale=0.38)
        _text(image, f"precision {_rate(m['precision'])}", 8, top + 52, scale=0.38)
        _text(image, f"steer agree {_rate(m['steering_agreement'])}", 8, top + 68, scale=0.38)
        _text(image, "x = 0", L["left"] - 48, top + 10, scale=0.35)
        _text(image, f"x = {frame_width}", L["left"] - 62, top + L["band"] - 2, scale=0.35)
        top += L["band"] + L["gap"]
    truth_decisions = [(r.frame, r.true_decision) for r in runs[0].records] if runs else []
    _strip(image, top, truth_decisions, column, "decision: truth")
    top += L["strip"] + L["strip_gap"]
    for run in runs:
        _strip(image, top, [(r.frame, r.decision) for r in run.records], column, f"decision: {run.configuration}")
        top += L["strip"] + L["strip_gap"]
    top += L["gap"]
    step = _tick_step(frames, column)
    for frame in range(0, frames, step):
        x = L["left"] + frame * column
        cv2.line(image, (x, top), (x, top + 5), COLOURS["frame"], 1)
        _text(image, str(frame), x - 4, top + 18, scale=0.35)
    _text(image, f"frame (time runs right; {frames / info['fps']:.1f} s)", 8, top + 18, scale=0.38)
    _legend(image, top + L["axis"] - 8)
    return image


def _file_name(sequence: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", sequence).strip("._") or "sequence"


def write_timelines(evaluation, folder) -> list[Path]:
    """Write ``folder/timeline-<sequence>.png`` for every sequence; the folder is made if absent.

    Returns
    -------
    list of Path
        The files written, in sequence order.
    """
    folder = Path(folder)
    folder.mkdir(exist_ok=True)
    written = []
    names = set()
    for sequence in evaluation.sequences:
        name = _file_name(sequence)
        while name in names:  # two sequences whose names differ only in odd characters
            name += "_"
        names.add(name)
        path = folder / f"timeline-{name}.png"
        ok, data = cv2.imencode(".png", draw_timeline(evaluation, sequence))
        if not ok:
            raise OSError(f"cannot encode the timeline of {sequence!r} as PNG")
        partial = folder / f".{path.name}.part"
        partial.write_bytes(data.tobytes())
        os.replace(partial, path)
        written.append(path)
    return written
