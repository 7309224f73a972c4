"""Frames from a recorded bag: ROS 2 (``.mcap``, ``.db3``, or a rosbag2 folder) and ROS 1 (``.bag``).

Read through the pure-Python ``rosbags`` package (``pip install 'bbme[bags]'``);
no ROS installation is needed. Each frame is stamped with its image header's
stamp, or, where a recorder left that zero, the time the message was recorded.
"""

from __future__ import annotations

import os
from pathlib import Path

from .base import FrameSource, InputError
from .rosimage import IMAGE_TYPES, ImageMessageError, message_to_bgr

__all__ = ["BagSource", "BAG_SUFFIXES", "is_bag"]

#: File suffixes opened as bags.
BAG_SUFFIXES = (".mcap", ".db3", ".bag")

INSTALL_HINT = "reading bags needs the rosbags package: pip install 'bbme[bags]'"


def is_bag(spec) -> bool:
    """True when ``spec`` names a bag: a bag suffix, or a folder holding ``metadata.yaml``."""
    if isinstance(spec, bool) or not isinstance(spec, (str, os.PathLike)):
        return False
    path = Path(spec)
    return path.suffix.lower() in BAG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").is_file())


def _stamp_ns(msg, recorded_ns: int) -> int:
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is not None:
        seconds = getattr(stamp, "sec", getattr(stamp, "secs", 0))
        nanos = getattr(stamp, "nanosec", getattr(stamp, "nsecs", 0))
        if seconds or nanos:
            return int(seconds) * 1_000_000_000 + int(nanos)
    return int(recorded_ns)


def _describe(topics: dict) -> str:
    return ", ".join(f"{name} ({info.msgtype})" for name, info in sorted(topics.items())) or "none"


class BagSource(FrameSource):
    """The images of one topic of a bag, in recording order.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.mcap``, ``.db3`` or ``.bag`` file, or a rosbag2 folder.
    topic : str or None, keyword-only
        The ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` topic.
        ``None`` takes the bag's only image topic; with several, the error
        lists them.

    Raises
    ------
    InputError
        When rosbags is missing, the bag cannot be read, or the topic is
        absent, ambiguous or not an image topic.
    """

    clock = "message"

    def __init__(self, path: str | os.PathLike, *, topic: str | None = None):
        super().__init__()
        if topic is not None and (not isinstance(topic, str) or not topic):
            raise TypeError(f"topic must be a non-empty string or None, got {type(topic).__name__} {topic!r}")
        path = Path(path)
        if not path.exists():
            raise InputError(f"no such file: {path}")
        try:
            from rosbags.highlevel import AnyReader, AnyReaderError
            from rosbags.typesys import Stores, get_typestore
        except ImportError:
            raise InputError(f"{path}: {INSTALL_HINT}") from None
        self.path = path
        try:
            self._reader = AnyReader([path], default_typestore=get_typestore(Stores.LATEST))
            self._reader.open()
        except (AnyReaderError, OSError, ValueError, KeyError) as exc:
            raise InputError(f"cannot read bag {path}: {exc}") from None
        try:
            self.topic = self._choose_topic(topic)
        except InputError:
            self._reader.close()
            raise
        self.name = f"bag {path} topic {self.topic}"
        self._connections = [c for c in self._reader.connections if c.topic == self.topic]
        self.frame_count = sum(c.msgcount for c in self._connections) or None
        duration_s = self._reader.duration / 1e9
        if self.frame_count and self.frame_count > 1 and duration_s > 0:
            self.fps = round((self.frame_count - 1) / duration_s, 3)

    def _choose_topic(self, topic: str | None) -> str:
        topics = self._reader.topics
        images = {name: info for name, info in topics.items() if info.msgtype in IMAGE_TYPES}
        if topic is not None:
            if topic not in topics:
                raise InputError(f"bag {self.path} has no topic {topic}; its image topics: {_describe(images)}")
            if topic not in images:
                raise InputError(f"topic {topic} of bag {self.path} holds {topics[topic].msgtype}, not images; "
                                 f"its image topics: {_describe(images)}")
            return topic
        if len(images) == 1:
            return next(iter(images))
        if not images:
            raise InputError(f"bag {self.path} has no image topic ({', '.join(IMAGE_TYPES)}); "
                             f"its topics: {_describe(topics)}")
        raise InputError(f"bag {self.path} has {len(images)} image topics, choose one with --topic: "
                         f"{_describe(images)}")

    def _timed_frames(self):
        from rosbags.highlevel import AnyReaderError
        from rosbags.rosbag1 import ReaderError as Ros1Error
        from rosbags.rosbag2 import ReaderError as Ros2Error

        number = 0
        try:
            for connection, recorded_ns, raw in self._reader.messages(connections=self._connections):
                number += 1
                msg = self._reader.deserialize(raw, connection.msgtype)
                try:
                    frame = message_to_bgr(msg)
                except ImageMessageError as exc:
                    raise InputError(f"{self.name}: message {number}: {exc}") from None
                yield frame, _stamp_ns(msg, recorded_ns)
        except (AnyReaderError, Ros1Error, Ros2Error) as exc:
            raise InputError(f"{self.name}: message {number + 1} cannot be read: {exc}") from None
        if number == 0:
            raise InputError(f"{self.name} holds no message")

    def close(self) -> None:
        if getattr(self, "_reader", None) is not None and self._reader.stack is not None:
            self._reader.close()
