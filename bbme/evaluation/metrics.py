"""Detection quality from per-frame records: pure functions, every definition in ``docs/EVALUATION.md``.

A run of one detector configuration over one sequence is a list of
:class:`FrameRecord`, one per frame that has a result (the first frame of a
stream has none and is left out). :func:`count` turns the records into
:class:`Counts` (sums that pool across sequences by ``+``) and
:func:`rates` turns counts into the reported numbers. A number whose
denominator is zero is ``None``, never 0 or 1 by accident.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass, field, fields
from typing import Sequence as SequenceOf

import numpy as np
from scipy.optimize import linear_sum_assignment

from .sequence import LABELS

__all__ = ["MIN_IOU", "FrameRecord", "Counts", "horizontal_iou", "match_frame", "count", "rates",
           "mean_of", "LABEL_NAMES", "RATE_KEYS"]

#: Horizontal IoU a reported obstacle needs with a true box to match it.
MIN_IOU = 0.3
#: Keys of :func:`rates`'s per-label recall: the labels, ``""`` as "unlabelled".
LABEL_NAMES = {label: label or "unlabelled" for label in LABELS}


@dataclass(frozen=True)
class FrameRecord:
    """What one configuration did on one frame, and the truth.

    Attributes
    ----------
    frame : int
        Index of the frame in the sequence (from 1: frame 0 has no result).
    truth : tuple of TruthBox
    reported : tuple of boxes
        The reported obstacles (anything with ``x0, y0, x1, y1``: ``bbme.Obstacle``), largest first.
    decision, true_decision : str
        The steering decision from the reported boxes, and from the true boxes.
    time_s : float
        Wall time of the detector's ``process`` call.
    fates : tuple of str
        Where each true box went (:data:`bbme.evaluation.losses.FATES`, one per
        box of ``truth``); empty when the run did not record them.
    """

    frame: int
    truth: tuple
    reported: tuple
    decision: str
    true_decision: str
    time_s: float
    fates: tuple = ()


def horizontal_iou(a, b) -> float:
    """Intersection over union of the x-extents ``[x0, x1)`` of two boxes, in [0, 1]."""
    inter = min(a.x1, b.x1) - max(a.x0, b.x0)
    if inter <= 0:
        return 0.0
    union = max(a.x1, b.x1) - min(a.x0, b.x0)
    return inter / union


def match_frame(truth: SequenceOf, reported: SequenceOf, *, min_iou: float = MIN_IOU) -> list[tuple[int, int, float]]:
    """One-to-one matching of one frame's true and reported boxes.

    Among the pairs whose horizontal IoU is at least ``min_iou``, the
    assignment of largest total IoU (``scipy.optimize.linear_sum_assignment``).

    Returns
    -------
    list of (truth index, reported index, iou)
    """
    if not truth or not reported:
        return []
    iou = np.array([[horizontal_iou(t, r) for r in reported] for t in truth])
    weight = np.where(iou >= min_iou - 1e-12, iou, 0.0)
    rows, cols = linear_sum_assignment(weight, maximize=True)
    return [(int(i), int(j), float(iou[i, j])) for i, j in zip(rows, cols) if weight[i, j] > 0]


@dataclass
class Counts:
    """Sums over frames, from which :func:`rates` derives every number; ``a + b`` pools two runs."""

    frames: int = 0
    frames_with_truth: int = 0
    frames_without_truth: int = 0
    false_alarm_frames: int = 0
    truth_boxes: int = 0
    reported_boxes: int = 0
    matched: int = 0
    top1_hits: int = 0
    centre_error_px: float = 0.0
    centre_error_fraction: float = 0.0
    agreements: int = 0
    changes: int = 0
    true_changes: int = 0
    spurious_changes: int = 0
    duration_s: float = 0.0
    tracks: int = 0
    delays: list = field(default_factory=list)
    label_truth: dict = field(default_factory=dict)
    label_matched: dict = field(default_factory=dict)
    fates: dict = field(default_factory=dict)
    time_s: float = 0.0

    def __add__(self, other: "Counts") -> "Counts":
        out = Counts()
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, dict):
                setattr(out, f.name, {k: a.get(k, 0) + b.get(k, 0) for k in {**a, **b}})
            else:
                setattr(out, f.name, a + b)
        return out

    @property
    def missed_tracks(self) -> int:
        return self.tracks - len(self.delays)


def _largest(boxes):
    return max(boxes, key=lambda b: (b.x1 - b.x0) * (b.y1 - b.y0)) if boxes else None


def count(records: SequenceOf[FrameRecord], *, fps: float, frame_width: int, min_iou: float = MIN_IOU) -> Counts:
    """Sum one run's records into :class:`Counts`.

    Parameters
    ----------
    records : sequence of FrameRecord
        One per frame with a result, in frame order.
    fps : float
        The sequence's frame rate: each record stands for ``1 / fps`` seconds.
    frame_width : int
        Image width in pixels, for the centre error as a fraction.
    min_iou : float
        See :func:`match_frame`.
    """
    if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps!r}")
    if isinstance(frame_width, bool) or not isinstance(frame_width, int) or frame_width < 1:
        raise ValueError(f"frame_width must be a positive int, got {frame_width!r}")
    c = Counts()
    first_seen: dict[int, int] = {}
    first_matched: dict[int, int] = {}
    previous = None
    for record in records:
        truth, reported = record.truth, record.reported
        pairs = match_frame(truth, reported, min_iou=min_iou)
        c.frames += 1
        c.truth_boxes += len(truth)
        c.reported_boxes += len(reported)
        c.matched += len(pairs)
        c.time_s += record.time_s
        if truth:
            c.frames_with_truth += 1
            largest = _largest(reported)
            if largest is not None and any(horizontal_iou(largest, t) >= min_iou - 1e-12 for t in truth):
                c.top1_hits += 1
        else:
            c.frames_without_truth += 1
            c.false_alarm_frames += bool(reported)
        for i, j, _ in pairs:
            error = abs((truth[i].x0 + truth[i].x1) / 2 - (reported[j].x0 + reported[j].x1) / 2)
            c.centre_error_px += error
            c.centre_error_fraction += error / frame_width
        matched_truth = {i for i, _, _ in pairs}
        for i, box in enumerate(truth):
            name = LABEL_NAMES.get(box.label, box.label)
            c.label_truth[name] = c.label_truth.get(name, 0) + 1
            c.label_matched[name] = c.label_matched.get(name, 0) + (i in matched_truth)
            first_seen.setdefault(box.track_id, record.frame)
            if i in matched_truth:
                first_matched.setdefault(box.track_id, record.frame)
        if record.fates:
            if len(record.fates) != len(truth):
                raise ValueError(f"frame {record.frame}: {len(record.fates)} fates for {len(truth)} true boxes")
            for fate in record.fates:
                c.fates[fate] = c.fates.get(fate, 0) + 1
        c.agreements += record.decision == record.true_decision
        if previous is not None:
            changed = record.decision != previous.decision
            truth_changed = record.true_decision != previous.true_decision
            c.changes += changed
            c.true_changes += truth_changed
            c.spurious_changes += changed and not truth_changed
        previous = record
    c.duration_s = c.frames / fps
    c.tracks = len(first_seen)
    c.delays = [first_matched[t] - first_seen[t] for t in first_seen if t in first_matched]
    return c


def _ratio(numerator, denominator):
    return numerator / denominator if denominator else None


def _shares(tally: dict) -> dict | None:
    total = sum(tally.values())
    return {key: n / total for key, n in tally.items()} if total else None


#: Every number :func:`rates` reports, in table order (``recall_by_label`` besides).
RATE_KEYS = ("recall", "precision", "false_alarm_rate", "top1_hit_rate", "centre_error_px",
             "centre_error_fraction", "steering_agreement", "changes_per_s", "spurious_changes_per_s",
             "true_changes_per_s", "delay_frames_mean", "delay_frames_median", "delay_frames_max",
             "missed_tracks", "tracks", "fps")


def rates(c: Counts) -> dict:
    """The reported numbers of :class:`Counts` (``docs/EVALUATION.md``, "Metrics"); None where undefined."""
    return {
        "recall": _ratio(c.matched, c.truth_boxes),
        "precision": _ratio(c.matched, c.reported_boxes),
        "false_alarm_rate": _ratio(c.false_alarm_frames, c.frames_without_truth),
        "top1_hit_rate": _ratio(c.top1_hits, c.frames_with_truth),
        "centre_error_px": _ratio(c.centre_error_px, c.matched),
        "centre_error_fraction": _ratio(c.centre_error_fraction, c.matched),
        "steering_agreement": _ratio(c.agreements, c.frames),
        "changes_per_s": _ratio(c.changes, c.duration_s),
        "spurious_changes_per_s": _ratio(c.spurious_changes, c.duration_s),
        "true_changes_per_s": _ratio(c.true_changes, c.duration_s),
        "delay_frames_mean": statistics.fmean(c.delays) if c.delays else None,
        "delay_frames_median": statistics.median(c.delays) if c.delays else None,
        "delay_frames_max": max(c.delays) if c.delays else None,
        "missed_tracks": c.missed_tracks,
        "tracks": c.tracks,
        "fps": _ratio(c.frames, c.time_s),
        "recall_by_label": {name: _ratio(c.label_matched.get(name, 0), c.label_truth.get(name, 0))
                            for name in LABEL_NAMES.values()},
        # Shares of the true boxes whose fate was recorded (docs/EVALUATION.md); None when none was.
        "fates": _shares(c.fates),
        "frames": c.frames,
        "truth_boxes": c.truth_boxes,
        "reported_boxes": c.reported_boxes,
        "matched": c.matched,
    }


def mean_of(metrics: SequenceOf[dict]) -> dict:
    """Each number's mean over runs, each run counting once, over the runs where it is defined.

    Counts (``missed_tracks``, ``tracks``, ``frames``, boxes) are summed.
    """
    summed = ("missed_tracks", "tracks", "frames", "truth_boxes", "reported_boxes", "matched")

    def mean(values):
        values = [v for v in values if v is not None]
        return statistics.fmean(values) if values else None

    out = {key: mean(m[key] for m in metrics) for key in RATE_KEYS if key not in summed}
    out.update({key: sum(m[key] for m in metrics) for key in summed})
    out["recall_by_label"] = {name: mean(m["recall_by_label"][name] for m in metrics)
                              for name in LABEL_NAMES.values()}
    out["sequences"] = len(metrics)
    return {key: out[key] for key in (*RATE_KEYS, "recall_by_label", "frames", "truth_boxes", "reported_boxes",
                                      "matched", "sequences")}
