"""Messages the node publishes, built from a frame's findings; message modules are imported by the caller.

Each builder takes the message classes it fills, so that this module imports
no ROS package and its logic is the same with the PyPI wheels and a system
ROS 2 (``vision_msgs`` differs between distributions: ``bbox.center`` is a
``Pose2D`` with ``position`` since Humble, ``x``/``y`` before).
"""

from __future__ import annotations

import json

from ..steering import Decision, Steering

__all__ = ["twist_values", "fill_twist", "fill_detections", "fill_diagnostics", "record_json"]


def record_json(record: dict) -> str:
    """The JSON text of a frame record (:func:`bbme.records.frame_record`), compact."""
    return json.dumps(record, separators=(",", ":"))


def twist_values(steering: Steering, *, forward_speed: float, turn_forward_speed: float,
                 turn_speed: float) -> tuple[float, float]:
    """(linear.x, angular.z) for a decision: ahead, a turn toward the free side (left is positive,
    REP 103), or standing still for ``"stop"``."""
    decision = steering.decision
    if decision == Decision.STRAIGHT:
        return float(forward_speed), 0.0
    if decision == Decision.LEFT:
        return float(turn_forward_speed), float(turn_speed)
    if decision == Decision.RIGHT:
        return float(turn_forward_speed), -float(turn_speed)
    return 0.0, 0.0


def fill_twist(twist, steering: Steering, **speeds):
    twist.linear.x, twist.angular.z = twist_values(steering, **speeds)
    return twist


def _boxes(record: dict):
    """(id, x0, y0, x1, y1, score) per confirmed track where the detector tracks, else per obstacle."""
    tracks = record.get("tracks") or []
    if tracks:
        for track in tracks:
            if track["confirmed"]:
                yield (f"track{track['id']}", track["x0"], track["y0"], track["x1"], track["y1"], 1.0)
        return
    for i, box in enumerate(record["obstacles"]):
        yield (f"obstacle{i + 1}", box["x0"], box["y0"], box["x1"], box["y1"], 1.0)


def fill_detections(array, header, record: dict, *, Detection2D, ObjectHypothesisWithPose):
    """A ``vision_msgs/Detection2DArray``: one detection per track (or obstacle), box centre and size
    in input pixels, class ``"obstacle"``."""
    array.header = header
    for ident, x0, y0, x1, y1, score in _boxes(record):
        detection = Detection2D()
        detection.header = header
        if hasattr(detection, "id"):
            detection.id = ident
        center = detection.bbox.center
        target = center.position if hasattr(center, "position") else center
        target.x, target.y = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        detection.bbox.size_x, detection.bbox.size_y = float(x1 - x0), float(y1 - y0)
        hypothesis = ObjectHypothesisWithPose()
        inner = hypothesis.hypothesis if hasattr(hypothesis, "hypothesis") else hypothesis
        if hasattr(inner, "class_id"):
            inner.class_id = "obstacle"
        else:
            inner.id = "obstacle"
        inner.score = score
        detection.results.append(hypothesis)
        array.detections.append(detection)
    return array


def fill_diagnostics(array, header, *, name: str, hardware_id: str, latency_s: float, record: dict,
                     DiagnosticStatus, KeyValue):
    """A ``diagnostic_msgs/DiagnosticArray`` with one status: the frame's latency and findings."""
    array.header = header
    status = DiagnosticStatus()
    status.level = DiagnosticStatus.OK
    status.name = name
    status.hardware_id = hardware_id
    status.message = f"{record['decision']}, {len(record['obstacles'])} obstacle(s), {latency_s * 1e3:.1f} ms"
    values = {"latency_s": f"{latency_s:.6f}", "frame": str(record["frame"]), "decision": record["decision"],
              "obstacles": str(len(record["obstacles"])), "detector_time_s": str(record.get("time_s", ""))}
    for key, value in values.items():
        status.values.append(KeyValue(key=key, value=value))
    array.status.append(status)
    return array
