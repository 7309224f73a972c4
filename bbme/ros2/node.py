"""The ROS 2 node: camera frames in, obstacles and a steering decision out.

Subscribes (sensor-data QoS: best effort, keep last, depth 1, so it always
works on the newest frame and never queues) to ``image``
(``sensor_msgs/Image``), or with ``transport:=compressed`` to
``image/compressed`` (``sensor_msgs/CompressedImage``). Publishes, for each
frame after the first, under the image's header:

- ``obstacles`` (``std_msgs/String``): the frame's JSON record
  (:func:`bbme.records.frame_record`: obstacles, tracks with time to
  contact where the detector tracks, decision, free space, ``latency_s``);
- ``detections`` (``vision_msgs/Detection2DArray``), where ``vision_msgs`` is
  importable: one detection per track, else per obstacle;
- ``decision`` (``std_msgs/String``): ``straight``, ``left``, ``right`` or
  ``stop``;
- ``cmd_vel`` (``geometry_msgs/Twist``) with ``publish_cmd_vel:=true``;
- ``annotated`` (``sensor_msgs/Image``, bgr8) with ``publish_annotated:=true``;
- ``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``): the latency from
  receiving the frame to publishing its findings (where diagnostic_msgs is
  missing: ``latency``, ``std_msgs/Float64`` in seconds). Each frame's
  latency is also logged at debug level, and a summary every 100 frames.

Every parameter (:mod:`bbme.ros2.params`) is read once, at start; names are
relative, so ``--ros-args -r image:=/camera/image_raw -r __ns:=/robot`` work
as for any node.
"""

from __future__ import annotations

import time
import warnings
from collections import deque

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rcl_interfaces.msg import ParameterDescriptor
from geometry_msgs.msg import Twist
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Float64, String

from .. import render
from ..detector import Detector
from ..records import frame_record
from ..sources.rosimage import ImageMessageError, bgr8_fields, message_to_bgr
from .convert import fill_detections, fill_diagnostics, fill_twist, record_json
from .params import TRANSPORTS, all_parameters, detector_parameters

__all__ = ["DetectorNode", "main"]

NODE_NAME = "bbme"
SUMMARY_EVERY = 100


def _optional(module: str, names: tuple[str, ...]):
    try:
        imported = __import__(module, fromlist=list(names))
        return tuple(getattr(imported, n) for n in names)
    except (ImportError, AttributeError):
        return None


class DetectorNode(Node):
    """The detector as a node; keyword arguments go to ``rclpy.node.Node``.

    Raises
    ------
    ValueError, TypeError
        A parameter out of range or of the wrong type, naming it.
    """

    def __init__(self, *, node_name: str = NODE_NAME, **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        self.options = self._read_parameters()
        self.detector = self._make_detector()
        self.latencies: deque[float] = deque(maxlen=SUMMARY_EVERY)
        self.frames = 0
        log = self.get_logger()

        transport = self.options["transport"]
        msg_type, topic = (Image, "image") if transport == "raw" else (CompressedImage, "image/compressed")
        self.subscription = self.create_subscription(msg_type, topic, self._on_image, qos_profile_sensor_data)
        self.json_pub = self.create_publisher(String, "obstacles", 10)
        self.decision_pub = self.create_publisher(String, "decision", 10)
        self.cmd_vel_pub = self.create_publisher(Twist, "cmd_vel", 10) if self.options["publish_cmd_vel"] else None
        self.annotated_pub = self.create_publisher(Image, "annotated", 10) if self.options["publish_annotated"] \
            else None
        self.vision = _optional("vision_msgs.msg", ("Detection2DArray", "Detection2D", "ObjectHypothesisWithPose"))
        self.detections_pub = self.create_publisher(self.vision[0], "detections", 10) if self.vision else None
        if not self.vision:
            log.info("vision_msgs is not importable: detections go out only as JSON on 'obstacles'")
        self.diagnostic = _optional("diagnostic_msgs.msg", ("DiagnosticArray", "DiagnosticStatus", "KeyValue"))
        if self.diagnostic:
            self.diagnostics_pub = self.create_publisher(self.diagnostic[0], "/diagnostics", 10)
        else:
            self.diagnostics_pub = self.create_publisher(Float64, "latency", 10)
            log.info("diagnostic_msgs is not importable: the latency goes out on 'latency' (std_msgs/Float64, s)")
        log.info(f"listening on {self.subscription.topic_name} ({msg_type.__name__}) with {self.detector.backend} "
                 f"({self.detector.variant})")

    # -- set-up ----------------------------------------------------------------

    def _read_parameters(self) -> dict:
        values = {}
        for spec in all_parameters():
            descriptor = ParameterDescriptor(description=spec.description, read_only=True, dynamic_typing=True)
            value = self.declare_parameter(spec.name, spec.default, descriptor).value
            if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
                value = float(value)  # margin:=0 means 0.0
            values[spec.name] = value
        if values["transport"] not in TRANSPORTS:
            raise ValueError(f"transport must be one of {', '.join(TRANSPORTS)}, got {values['transport']!r}")
        for name in ("forward_speed", "turn_forward_speed", "turn_speed"):
            if isinstance(values[name], bool) or not isinstance(values[name], (int, float)):
                raise TypeError(f"{name} must be a number, got {type(values[name]).__name__} {values[name]!r}")
        if isinstance(values["fps"], bool) or not isinstance(values["fps"], (int, float)) or values["fps"] < 0:
            raise ValueError(f"fps must be a number >= 0 (0: unknown), got {values['fps']!r}")
        return values

    def _make_detector(self) -> Detector:
        kwargs = {spec.name: None if spec.none_as_empty and self.options[spec.name] == "" else self.options[spec.name]
                  for spec in detector_parameters()}
        kwargs["fps"] = float(self.options["fps"]) or None
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            detector = Detector(**kwargs, maps=False)
        for warning in caught:
            self.get_logger().warning(str(warning.message))
        return detector

    # -- per frame -------------------------------------------------------------

    def _on_image(self, msg) -> None:
        received = time.perf_counter()
        try:
            frame = message_to_bgr(msg)
        except ImageMessageError as exc:
            self.get_logger().warning(f"frame skipped: {exc}", throttle_duration_sec=5.0)
            return
        detector = self.detector
        if detector.geometry is None:
            detector.process(frame)  # kernels compile on their first launch: keep that out of any frame
            detector.process(frame)
            detector.reset()
        elif frame.shape != detector.geometry.frame_shape:
            self.get_logger().warning(f"frame size changed to {frame.shape[1]}x{frame.shape[0]}: a new stream starts")
            detector.reset()
        tick = time.perf_counter()
        result = detector.process(frame)
        seconds = time.perf_counter() - tick
        if result is None:
            return
        steering = result.steering
        stamp = msg.header.stamp
        record = frame_record(result, stamp_ns=stamp.sec * 1_000_000_000 + stamp.nanosec, seconds=seconds)
        self._publish(msg.header, frame, result, steering, record, received)

    def _publish(self, header, frame, result, steering, record: dict, received: float) -> None:
        self.decision_pub.publish(String(data=steering.decision.value))
        if self.cmd_vel_pub is not None:
            self.cmd_vel_pub.publish(fill_twist(Twist(), steering, forward_speed=self.options["forward_speed"],
                                                turn_forward_speed=self.options["turn_forward_speed"],
                                                turn_speed=self.options["turn_speed"]))
        if self.detections_pub is not None:
            array_type, detection_type, hypothesis_type = self.vision
            self.detections_pub.publish(fill_detections(array_type(), header, record, Detection2D=detection_type,
                                                        ObjectHypothesisWithPose=hypothesis_type))
        if self.annotated_pub is not None:
            fields = bgr8_fields(render.annotate(frame, result, steering))
            image = Image(header=header, height=fields["height"], width=fields["width"], encoding="bgr8",
                          is_bigendian=0, step=fields["step"])
            image.data = fields["data"].tobytes()
            self.annotated_pub.publish(image)
        latency = time.perf_counter() - received
        record["latency_s"] = round(latency, 6)
        self.json_pub.publish(String(data=record_json(record)))
        self._report_latency(header, latency, record)

    def _report_latency(self, header, latency: float, record: dict) -> None:
        if self.diagnostic:
            array_type, status_type, key_value = self.diagnostic
            self.diagnostics_pub.publish(fill_diagnostics(
                array_type(), header, name=f"{self.get_name()}: obstacle detection", hardware_id=self.detector.backend,
                latency_s=latency, record=record, DiagnosticStatus=status_type, KeyValue=key_value))
        else:
            self.diagnostics_pub.publish(Float64(data=latency))
        self.frames += 1
        self.latencies.append(latency)
        log = self.get_logger()
        log.debug(f"frame {record['frame']}: {record['decision']}, {len(record['obstacles'])} obstacle(s), "
                  f"latency {latency * 1e3:.1f} ms")
        if self.frames % SUMMARY_EVERY == 0:
            p50, p99 = np.percentile(list(self.latencies), [50, 99]) * 1e3
            log.info(f"{self.frames} frames; latency over the last {len(self.latencies)}: p50 {p50:.1f} ms, "
                     f"p99 {p99:.1f} ms")


def main(argv: list[str]) -> int:
    """Run the node until Ctrl-C (or a shutdown); ``argv`` may hold ``--ros-args ...``.

    Returns 0, or 2 after one line on stderr for a bad parameter.
    """
    import sys

    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=argv)
    node = None
    try:
        try:
            node = DetectorNode()
        except (TypeError, ValueError) as exc:
            print(f"bbme: {exc}", file=sys.stderr, flush=True)
            return 2
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
