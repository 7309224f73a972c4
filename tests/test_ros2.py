"""``bbme ros2``: the node in this process and as the command in a subprocess, fed a clip's frames,
its messages compared with ``bbme.Detector`` run here on the same frames.

Discovery is kept on this machine (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``),
on a domain id chosen per test run, under a namespace of its own.
"""

from __future__ import annotations

import inspect
import json
import os
import random
import signal
import subprocess
import sys
import time
import uuid

import cv2
import numpy as np
import pytest

import bbme
from bbme import render
from bbme.ros2 import missing
from bbme.ros2.convert import fill_detections, twist_values
from bbme.ros2.params import all_parameters, detector_parameters
from bbme.synthetic import SyntheticClip

from conftest import skip_unless_required

ROS_ENV = {"ROS_DOMAIN_ID": str(random.SystemRandom().randint(1, 101)), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
SPEEDS = {"forward_speed": 0.3, "turn_forward_speed": 0.1, "turn_speed": 0.7}


@pytest.fixture(scope="module")
def frames():
    return list(SyntheticClip(8, height=120, width=160, seed=5))


def expected(frames):
    """(record fields, steering, annotated image) per frame after the first."""
    det = bbme.Detector(backend="numpy", maps=False)
    out = []
    for frame in frames:
        result = det.process(frame)
        if result is not None:
            steering = result.steering  # what the outputs carry: the decision after hysteresis
            fields = {"frame": result.frame_index, "threshold": result.threshold,
                      "obstacles": [o.as_dict() for o in result.obstacles], **steering.as_dict()}
            out.append((fields, steering, render.annotate(frame, result, steering)))
    return out


# -- without ROS -----------------------------------------------------------------


def test_importing_bbme_never_imports_rclpy():
    code = ("import sys, bbme, bbme.ros2, bbme.ros2.params, bbme.ros2.convert, bbme.commands.ros2, bbme.cli; "
            "bbme.cli.build_parser(); bbme.ros2.params.all_parameters(); "
            "sys.exit('rclpy imported' if 'rclpy' in sys.modules else 0)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr


def test_without_ros_the_command_says_what_to_install():
    code = "import sys; sys.modules['rclpy'] = None; from bbme.cli import main; sys.exit(main(['ros2']))"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert run.returncode == 1
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and "pip install 'bbme[ros2]'" in lines[0] and "/opt/ros/<distro>" in lines[0]


def test_every_detector_option_is_a_parameter():
    options = {n for n, p in inspect.signature(bbme.Detector.__init__).parameters.items()
               if p.kind is inspect.Parameter.KEYWORD_ONLY} - {"maps", "fps"}
    specs = {s.name: s for s in detector_parameters()}
    assert set(specs) == options
    assert all(s.description and "bbme.Detector's" not in s.description for s in specs.values())
    assert specs["variant"].default == "" and specs["block_size"].default == 8
    names = [s.name for s in all_parameters()]
    assert len(names) == len(set(names))
    assert {"preset", "path_width", "margin", "fps", "publish_cmd_vel", "transport"} <= set(names)


def test_twist_and_detections_from_a_record():
    decisions = {d: bbme.Steering(bbme.Decision(d), (), None, 0, 1, 10) for d in ("straight", "left", "right", "stop")}
    assert twist_values(decisions["straight"], **SPEEDS) == (0.3, 0.0)
    assert twist_values(decisions["left"], **SPEEDS) == (0.1, 0.7)
    assert twist_values(decisions["right"], **SPEEDS) == (0.1, -0.7)
    assert twist_values(decisions["stop"], **SPEEDS) == (0.0, 0.0)

    class Msg:  # stands in for vision_msgs' classes (Humble and later layout)
        def __init__(self, **fields):
            self.__dict__.update(fields)

    def detection():
        return Msg(header=None, id="", results=[], bbox=Msg(center=Msg(position=Msg(x=0.0, y=0.0), theta=0.0),
                                                             size_x=0.0, size_y=0.0))

    record = {"obstacles": [{"x0": 10, "y0": 20, "x1": 50, "y1": 100, "blocks": 9}]}
    array = fill_detections(Msg(header=None, detections=[]), "hdr", record, Detection2D=detection,
                            ObjectHypothesisWithPose=lambda: Msg(hypothesis=Msg(class_id="", score=0.0)))
    (only,) = array.detections
    assert (only.bbox.center.position.x, only.bbox.center.position.y, only.bbox.size_x, only.bbox.size_y) == \
        (30.0, 60.0, 40.0, 80.0)
    assert only.id == "obstacle1" and only.results[0].hypothesis.class_id == "obstacle" and array.header == "hdr"
    tracks = [{"id": 7, "x0": 0, "y0": 0, "x1": 4, "y1": 2, "confirmed": True},
              {"id": 8, "x0": 0, "y0": 0, "x1": 9, "y1": 9, "confirmed": False}]
    array = fill_detections(Msg(header=None, detections=[]), "hdr", dict(record, tracks=tracks), Detection2D=detection,
                            ObjectHypothesisWithPose=lambda: Msg(hypothesis=Msg(class_id="", score=0.0)))
    assert [d.id for d in array.detections] == ["track7"] and array.detections[0].bbox.size_x == 4.0


# -- with ROS ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def ros():
    problem = missing()
    if problem:
        skip_unless_required("ros2", problem)
    with pytest.MonkeyPatch.context() as patch:
        for key, value in ROS_ENV.items():
            patch.setenv(key, value)
        yield


def image_message(frame, i, *, compressed=False):
    from sensor_msgs.msg import CompressedImage, Image

    if compressed:
        msg = CompressedImage(format="png", data=cv2.imencode(".png", frame)[1].tobytes())
    else:
        msg = Image(height=frame.shape[0], width=frame.shape[1], encoding="bgr8", is_bigendian=0,
                    step=frame.shape[1] * 3, data=frame.tobytes())
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1000 + i, 250
    msg.header.frame_id = "camera"
    return msg


class Harness:
    """A test node that publishes frames and records what the detector node publishes."""

    def __init__(self, context, namespace, *, compressed=False):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import CompressedImage, Image
        from std_msgs.msg import String
        import rclpy.node

        self.node = rclpy.node.Node("bbme_test_harness", namespace=namespace, context=context)
        topic, msg_type = ("image/compressed", CompressedImage) if compressed else ("image", Image)
        self.publisher = self.node.create_publisher(msg_type, topic, qos_profile_sensor_data)
        self.got = {name: [] for name in ("obstacles", "decision", "cmd_vel", "annotated", "diagnostics")}
        for name, kind, topic in (("obstacles", String, "obstacles"), ("decision", String, "decision"),
                                  ("cmd_vel", Twist, "cmd_vel"), ("annotated", Image, "annotated"),
                                  ("diagnostics", DiagnosticArray, "/diagnostics")):
            self.node.create_subscription(kind, topic, lambda msg, name=name: self.got[name].append(msg), 50)


def spin_until(executor, condition, timeout=30.0):
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out waiting for the node"
        executor.spin_once(timeout_sec=0.02)


@pytest.mark.parametrize("compressed", [False, True], ids=["raw", "compressed"])
def test_node_in_process_publishes_what_the_detector_finds(ros, frames, compressed):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from bbme.ros2.node import DetectorNode

    namespace = f"/bbme_test_{uuid.uuid4().hex[:8]}"
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        overrides = [Parameter("backend", value="numpy"), Parameter("publish_cmd_vel", value=True),
                     Parameter("publish_annotated", value=True),
                     Parameter("transport", value="compressed" if compressed else "raw"),
                     *[Parameter(k, value=v) for k, v in SPEEDS.items()]]
        node = DetectorNode(context=context, namespace=namespace, parameter_overrides=overrides)
        harness = Harness(context, namespace, compressed=compressed)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(harness.node)
        spin_until(executor, lambda: harness.publisher.get_subscription_count() > 0)
        assert node.detector.backend == "numpy"
        for i, frame in enumerate(frames):
            harness.publisher.publish(image_message(frame, i, compressed=compressed))
            # One frame at a time, as a camera slower than the detector would deliver them.
            spin_until(executor, lambda: node.detector.frame_index == i + 1
                       and all(len(v) == i for v in harness.got.values()))
        executor.shutdown()
        node.destroy_node()
        harness.node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)

    want = expected(frames)
    records = [json.loads(m.data) for m in harness.got["obstacles"]]
    assert [{k: r[k] for k in fields} for r, (fields, _, _) in zip(records, want)] == [w[0] for w in want]
    assert [r["stamp_ns"] for r in records] == [(1000 + i) * 1_000_000_000 + 250 for i in range(1, len(frames))]
    assert all(r["latency_s"] > 0 for r in records)
    assert [m.data for m in harness.got["decision"]] == [w[0]["decision"] for w in want]
    assert [(m.linear.x, m.angular.z) for m in harness.got["cmd_vel"]] == \
        [twist_values(w[1], **SPEEDS) for w in want]
    for msg, (_, _, image) in zip(harness.got["annotated"], want):
        assert (msg.height, msg.width, msg.encoding, msg.header.frame_id) == (120, 160, "bgr8", "camera")
        np.testing.assert_array_equal(np.frombuffer(bytes(msg.data), np.uint8).reshape(image.shape), image)
    for msg, record in zip(harness.got["diagnostics"], records):
        values = {kv.key: kv.value for kv in msg.status[0].values}
        assert float(values["latency_s"]) > 0 and values["decision"] == record["decision"]


def test_bad_parameter_is_one_line(ros):
    run = subprocess.run([sys.executable, "-m", "bbme", "ros2", "--ros-args", "-p", "block_size:=0",
                          "-r", f"__ns:=/bbme_test_{uuid.uuid4().hex[:8]}"],
                         capture_output=True, text=True, timeout=120, env={**os.environ, **ROS_ENV})
    assert run.returncode == 2, run.stderr
    assert run.stderr.strip().splitlines()[-1] == "bbme: block_size must be >= 1, got 0"


def test_bbme_ros2_command_with_ros_args(ros, frames):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    namespace = f"/bbme_test_{uuid.uuid4().hex[:8]}"
    proc = subprocess.Popen([sys.executable, "-m", "bbme", "ros2", "--ros-args", "-r", f"__ns:={namespace}",
                             "-p", "backend:=numpy", "-p", "publish_cmd_vel:=true"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**os.environ, **ROS_ENV},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        harness = Harness(context, namespace)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(harness.node)
        spin_until(executor, lambda: harness.publisher.get_subscription_count() > 0, timeout=60)
        stamps = []
        for i, frame in enumerate(frames):
            # One frame at a time; the first the node gets only primes its stream, so it answers nothing, and
            # a best-effort frame sent while discovery is still settling on the node's side may not arrive.
            harness.publisher.publish(image_message(frame, i))
            end = time.monotonic() + 3.0
            spin_until(executor, lambda: time.monotonic() > end
                       or min(len(harness.got["obstacles"]), len(harness.got["cmd_vel"])) > len(stamps))
            stamps = [json.loads(m.data)["stamp_ns"] for m in harness.got["obstacles"]]
        executor.shutdown()
        harness.node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        proc.send_signal(signal.SIGINT)
        try:
            output = proc.communicate(timeout=30)[0]
        except subprocess.TimeoutExpired:
            proc.kill()
            output = proc.communicate()[0]
    assert proc.returncode == 0, output
    assert "listening on " + namespace + "/image" in output
    records = [json.loads(m.data) for m in harness.got["obstacles"]]
    first = (records[0]["stamp_ns"] - 250) // 1_000_000_000 - 1000  # the first frame compared with its predecessor
    assert 1 <= first <= 2 and len(records) == len(frames) - first
    assert [r["stamp_ns"] for r in records] == [(1000 + i) * 1_000_000_000 + 250 for i in range(first, len(frames))]
    want = expected(frames[first - 1:])
    assert [{k: r[k] for k in fields} for r, (fields, _, _) in zip(records, want)] == [w[0] for w in want]
    assert [(m.linear.x, m.angular.z) for m in harness.got["cmd_vel"]] == \
        [twist_values(w[1], forward_speed=0.2, turn_forward_speed=0.05, turn_speed=0.5) for w in want]
