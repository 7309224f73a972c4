"""Timeline pictures: written, of the documented size, and showing truth, detections and decisions."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from bbme import Obstacle
from bbme.evaluation import Evaluation
from bbme.evaluation.metrics import FrameRecord, count, rates
from bbme.evaluation.runner import Run
from bbme.evaluation.sequence import TruthBox
from bbme.evaluation.timeline import COLOURS, DECISION_COLOURS, LAYOUT, draw_timeline, timeline_size, write_timelines


def _run(config, sequence, frames, shift):
    records = []
    for f in range(1, frames):
        truth = (TruthBox(1, 10 + 2 * f, 40, 60 + 2 * f, 100, "crossing"),) if f < frames - 5 else ()
        reported = (Obstacle(10 + 2 * f + shift, 40, 60 + 2 * f + shift, 100),) if truth and f % 3 else ()
        records.append(FrameRecord(f, truth, reported, "left" if reported else "straight",
                                   "left" if truth else "straight", 0.001))
    counts = count(records, fps=20, frame_width=200)
    return Run(config, sequence, "numpy", "reference", 200, records, counts, rates(counts))


@pytest.fixture
def evaluation():
    runs = [_run("near", "walk", 40, 5), _run("far", "walk", 40, 60), _run("near", "long", 300, 0),
            _run("far", "long", 300, 0)]
    return Evaluation(
        configurations={n: {"name": n, "detector": {}, "description": ""} for n in ("near", "far")},
        sequences={name: {"kind": "generated", "camera": "pan", "fps": 20.0, "frame_count": n, "info": {}}
                   for name, n in (("walk", 40), ("long", 300))},
        runs=runs, settings={"path_width": 0.3, "margin": 0.0, "min_iou": 0.3})


def _has(image, colour) -> bool:
    return bool((image == np.array(colour, np.uint8)).all(axis=2).any())


def test_size_follows_the_layout():
    L = LAYOUT
    height = L["title"] + 2 * (L["band"] + L["gap"]) + 3 * (L["strip"] + L["strip_gap"]) + L["gap"] + L["axis"] \
        + L["legend"]
    assert timeline_size(40, 2) == (height, max(L["min_width"], L["left"] + 40 * 8 + L["right"]))
    assert timeline_size(1000, 2)[1] == L["left"] + 1000 * 1 + L["right"]  # one pixel a frame


def test_the_picture_shows_matches_misses_false_alarms_and_decisions(evaluation):
    image = draw_timeline(evaluation, "walk")
    assert image.shape == (*timeline_size(40, 2), 3) and image.dtype == np.uint8
    for name in ("truth_matched", "truth_missed"):
        assert _has(image, COLOURS[name]), name
    for decision in ("left", "straight"):
        assert _has(image, DECISION_COLOURS[decision]), decision
    # "far" reports boxes 60 px off the truth: false alarms (orange edges) in its band only.
    top = LAYOUT["title"]
    near = image[top:top + LAYOUT["band"]]
    far = image[top + LAYOUT["band"] + LAYOUT["gap"]:top + 2 * LAYOUT["band"] + LAYOUT["gap"]]
    assert _has(far, COLOURS["reported_false"]) and not _has(near, COLOURS["reported_false"])
    assert _has(near, COLOURS["reported_matched"])
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 20  # not blank


def test_write_timelines_one_png_per_sequence(evaluation, tmp_path):
    files = write_timelines(evaluation, tmp_path / "timelines")
    assert [p.name for p in files] == ["timeline-walk.png", "timeline-long.png"]
    for path, frames in zip(files, (40, 300)):
        image = cv2.imread(str(path))
        assert image.shape == (*timeline_size(frames, 2), 3)
        assert image.std() > 10
    assert sorted(p.name for p in (tmp_path / "timelines").iterdir()) == ["timeline-long.png", "timeline-walk.png"]


def test_unknown_sequence(evaluation):
    with pytest.raises(ValueError, match="sequence must be one of"):
        draw_timeline(evaluation, "nope")
