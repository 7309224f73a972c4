"""``bbme ros2 [--ros-args ...]``: run the detector as a ROS 2 node (see :mod:`bbme.ros2.node`)."""

from __future__ import annotations

import argparse
import sys

from ..ros2 import missing


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = ("Subscribes to 'image' (sensor_msgs/Image; 'image/compressed' with -p transport:=compressed); "
                     "publishes 'obstacles' (JSON), 'detections' (vision_msgs, where installed), 'decision', "
                     "optionally 'cmd_vel' and 'annotated', and the latency on /diagnostics. Example: bbme ros2 "
                     "--ros-args -r image:=/camera/image_raw -p backend:=opencl -p publish_cmd_vel:=true")
    parser.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=None,
                        help="ROS arguments, as for any node: -p NAME:=VALUE parameters (every detector option, "
                             "e.g. -p block_size:=8), -r FROM:=TO remappings, --params-file FILE, --log-level LEVEL")


def run(args: argparse.Namespace) -> int:
    problem = missing()
    if problem:
        print(f"bbme: {problem}", file=sys.stderr, flush=True)
        return 1
    from ..ros2.node import main

    ros_args = [] if args.ros_args is None else ["--ros-args", *args.ros_args]
    return main(["bbme", *ros_args])
