"""Metrics on hand-made records, with exact expected numbers."""

from __future__ import annotations

import pytest

from bbme import Obstacle
from bbme.evaluation.metrics import (FrameRecord, count, horizontal_iou, match_frame, mean_of, rates)
from bbme.evaluation.sequence import TruthBox


def T(x0, x1, track=1, label=""):
    return TruthBox(track, x0, 100, x1, 200, label)


def R(x0, x1, height=100):
    return Obstacle(x0, 100, x1, 100 + height)


def record(frame, truth, reported, decision="straight", true_decision="straight", time_s=0.01):
    return FrameRecord(frame, tuple(truth), tuple(reported), decision, true_decision, time_s)


def test_horizontal_iou():
    assert horizontal_iou(T(0, 10), R(5, 15)) == pytest.approx(5 / 15)
    assert horizontal_iou(T(0, 10), R(0, 10, height=3)) == 1.0  # rows do not count
    assert horizontal_iou(T(0, 10), R(10, 20)) == 0.0  # touching
    assert horizontal_iou(T(0, 10), R(30, 40)) == 0.0
    assert horizontal_iou(T(0, 100), R(20, 50)) == pytest.approx(0.3)


def test_two_reported_boxes_compete_for_one_truth():
    pairs = match_frame([T(0, 100)], [R(0, 60), R(0, 90)])
    assert [(i, j) for i, j, _ in pairs] == [(0, 1)]
    assert pairs[0][2] == pytest.approx(0.9)


def test_matching_maximises_total_iou_not_greedily():
    # Greedy would take R1-T1 (0.9) and leave both others unmatched; the optimum pairs R1-T2 and R2-T1.
    truth = [T(0, 100, 1), T(40, 140, 2)]
    reported = [R(10, 100), R(0, 70)]
    pairs = sorted(match_frame(truth, reported))
    assert [(i, j) for i, j, _ in pairs] == [(0, 1), (1, 0)]
    assert [round(iou, 4) for _, _, iou in pairs] == [0.7, round(60 / 130, 4)]


def test_pairs_below_the_threshold_never_match():
    assert match_frame([T(0, 100)], [R(0, 29)]) == []  # IoU 0.29
    assert len(match_frame([T(0, 100)], [R(0, 30)])) == 1  # IoU exactly 0.3
    assert match_frame([], [R(0, 10)]) == [] and match_frame([T(0, 10)], []) == []


def _records():
    return [
        record(1, [T(10, 30, 1, "approaching")], [], "straight", "straight"),
        record(2, [T(10, 30, 1, "approaching")], [R(12, 30)], "left", "straight"),
        record(3, [], [R(50, 60)], "left", "left"),
        record(4, [], [], "left", "left"),
        record(5, [T(12, 32, 1, "approaching"), T(60, 80, 2, "crossing"), T(90, 100, 3, "receding")],
               [R(60, 82, height=50), R(0, 5, height=10)], "straight", "straight"),
    ]


def test_every_metric_on_a_hand_made_run():
    m = rates(count(_records(), fps=10, frame_width=100))
    assert m["frames"] == 5 and m["truth_boxes"] == 5 and m["reported_boxes"] == 4 and m["matched"] == 2
    assert m["recall"] == pytest.approx(2 / 5)
    assert m["precision"] == pytest.approx(2 / 4)
    assert m["false_alarm_rate"] == pytest.approx(1 / 2)
    assert m["top1_hit_rate"] == pytest.approx(2 / 3)
    assert m["centre_error_px"] == pytest.approx(1.0)  # |20 - 21| and |70 - 71|
    assert m["centre_error_fraction"] == pytest.approx(0.01)
    assert m["steering_agreement"] == pytest.approx(4 / 5)
    # 5 frames at 10 fps = 0.5 s; the decision changes at frames 2 and 5, the truth at 3 and 5.
    assert m["changes_per_s"] == pytest.approx(4.0)
    assert m["true_changes_per_s"] == pytest.approx(4.0)
    assert m["spurious_changes_per_s"] == pytest.approx(2.0)  # frame 2 only
    assert m["tracks"] == 3 and m["missed_tracks"] == 1
    assert m["delay_frames_mean"] == pytest.approx(0.5)  # track 1: 1 frame, track 2: 0
    assert m["delay_frames_median"] == pytest.approx(0.5) and m["delay_frames_max"] == 1
    assert m["fps"] == pytest.approx(100.0)
    assert m["recall_by_label"] == {"approaching": pytest.approx(1 / 3), "crossing": 1.0, "receding": 0.0,
                                    "followed": None, "unlabelled": None}


def test_zero_denominators_are_none_not_zero_or_one():
    m = rates(count([], fps=10, frame_width=100))
    for key in ("recall", "precision", "false_alarm_rate", "top1_hit_rate", "centre_error_px",
                "steering_agreement", "changes_per_s", "spurious_changes_per_s", "delay_frames_mean", "fps"):
        assert m[key] is None, key
    assert m["tracks"] == 0 and m["missed_tracks"] == 0


def test_no_detections_gives_zero_recall_and_undefined_precision():
    records = [record(i, [T(10, 50)], []) for i in range(1, 4)]
    m = rates(count(records, fps=10, frame_width=100))
    assert m["recall"] == 0.0 and m["precision"] is None and m["top1_hit_rate"] == 0.0
    assert m["false_alarm_rate"] is None  # every frame has truth
    assert m["missed_tracks"] == 1 and m["delay_frames_mean"] is None and m["centre_error_px"] is None


def test_empty_frames_only_measure_false_alarms():
    records = [record(1, [], []), record(2, [], [R(0, 10)]), record(3, [], [R(0, 10), R(50, 60)])]
    m = rates(count(records, fps=10, frame_width=100))
    assert m["false_alarm_rate"] == pytest.approx(2 / 3)
    assert m["recall"] is None and m["precision"] == 0.0 and m["top1_hit_rate"] is None


def test_counts_pool_and_means_count_each_run_once():
    a = count(_records(), fps=10, frame_width=100)
    b = count([record(1, [T(0, 50)], [R(0, 50)]), record(2, [T(0, 50)], [R(0, 50)])], fps=10, frame_width=100)
    pooled = rates(a + b)
    assert pooled["recall"] == pytest.approx(4 / 7) and pooled["tracks"] == 4
    assert pooled["changes_per_s"] == pytest.approx(2 / 0.7)
    assert pooled["recall_by_label"]["unlabelled"] == 1.0
    mean = mean_of([rates(a), rates(b)])
    assert mean["recall"] == pytest.approx((2 / 5 + 1) / 2)
    assert mean["false_alarm_rate"] == pytest.approx(1 / 2)  # only run a defines it
    assert mean["tracks"] == 4 and mean["sequences"] == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"fps": 0, "frame_width": 100}, "fps must be a positive number"),
    ({"fps": 10, "frame_width": 0}, "frame_width must be a positive int"),
])
def test_count_validates_its_options(kwargs, message):
    with pytest.raises(ValueError, match=message):
        count([], **kwargs)
