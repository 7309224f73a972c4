"""ROS image messages to BGR frames and back, with NumPy and OpenCV only (no ROS installation).

Works on any object with the fields of ``sensor_msgs/Image`` (``height``,
``width``, ``encoding``, ``step``, ``is_bigendian``, ``data``) or of
``sensor_msgs/CompressedImage`` (``format``, ``data``): messages read from a
bag by ``rosbags`` and messages received by ``rclpy`` alike.
"""

from __future__ import annotations

import cv2
import numpy as np

from .base import InputError

__all__ = ["ImageMessageError", "IMAGE_ENCODINGS", "IMAGE_TYPES", "message_to_bgr", "bgr8_fields"]

#: ROS message types that carry camera images.
IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")

# encoding -> (channels, bytes per channel, OpenCV conversion to BGR or None)
_ENCODINGS = {
    "bgr8": (3, 1, None),
    "rgb8": (3, 1, cv2.COLOR_RGB2BGR),
    "bgra8": (4, 1, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, 1, cv2.COLOR_RGBA2BGR),
    "mono8": (1, 1, cv2.COLOR_GRAY2BGR),
    "8UC1": (1, 1, cv2.COLOR_GRAY2BGR),
    "8UC3": (3, 1, None),
    "mono16": (1, 2, cv2.COLOR_GRAY2BGR),
    "yuv422": (2, 1, cv2.COLOR_YUV2BGR_UYVY),  # ROS's yuv422 is UYVY byte order
    "uyvy": (2, 1, cv2.COLOR_YUV2BGR_UYVY),
    "yuv422_yuy2": (2, 1, cv2.COLOR_YUV2BGR_YUY2),
    "yuyv": (2, 1, cv2.COLOR_YUV2BGR_YUY2),
}
#: The ``sensor_msgs/Image`` encodings :func:`message_to_bgr` decodes.
IMAGE_ENCODINGS = tuple(_ENCODINGS)


class ImageMessageError(InputError):
    """An image message that cannot be decoded."""


def _bytes(data) -> np.ndarray:
    if isinstance(data, np.ndarray):
        return data.reshape(-1).view(np.uint8) if data.dtype.itemsize == 1 else data.view(np.uint8).reshape(-1)
    try:
        return np.frombuffer(memoryview(data), np.uint8)
    except TypeError:  # a plain list of ints
        return np.asarray(data, dtype=np.uint8)


def _raw_to_bgr(msg) -> np.ndarray:
    encoding = str(msg.encoding)
    if encoding not in _ENCODINGS:
        raise ImageMessageError(f"image encoding {encoding!r} is not supported; supported: "
                                f"{', '.join(IMAGE_ENCODINGS)}")
    channels, depth, conversion = _ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row = width * channels * depth
    data = _bytes(msg.data)
    if height <= 0 or width <= 0:
        raise ImageMessageError(f"image message is {width}x{height}: empty")
    if step < row or data.size < step * (height - 1) + row:
        raise ImageMessageError(f"image message {width}x{height} {encoding} holds {data.size} bytes "
                                f"with a step of {step}; it needs at least {row} per row")
    if data.size < step * height:
        data = np.concatenate([data, np.zeros(step * height - data.size, np.uint8)])
    # Rows may be padded to ``step`` bytes: keep each row's pixels only.
    rows = data[: step * height].reshape(height, step)[:, :row]
    if depth == 2:
        order = ">u2" if msg.is_bigendian else "<u2"
        image = (rows.copy().view(order).astype(np.uint16) >> 8).astype(np.uint8).reshape(height, width)
    else:
        image = rows.reshape(height, width, channels) if channels > 1 else rows.reshape(height, width)
    image = np.ascontiguousarray(image)
    return image if conversion is None else cv2.cvtColor(image, conversion)


def _compressed_to_bgr(msg) -> np.ndarray:
    image = cv2.imdecode(_bytes(msg.data), cv2.IMREAD_COLOR)
    if image is None:
        raise ImageMessageError(f"compressed image ({str(msg.format) or 'no format'}) cannot be decoded: "
                                f"not a JPEG or PNG OpenCV can read, or corrupt")
    return image


def message_to_bgr(msg) -> np.ndarray:
    """Decode a ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage`` to a BGR frame.

    Parameters
    ----------
    msg : Image or CompressedImage message
        ``Image`` in one of :data:`IMAGE_ENCODINGS` (rows may be padded to
        ``step``; 16-bit grey keeps its high byte); ``CompressedImage`` in
        JPEG or PNG.

    Returns
    -------
    (height, width, 3) uint8
        BGR, a new array.

    Raises
    ------
    ImageMessageError
        One line saying why the message cannot be decoded.
    """
    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        return _compressed_to_bgr(msg)
    if not all(hasattr(msg, name) for name in ("encoding", "height", "width", "step", "data")):
        raise TypeError(f"msg must be a sensor_msgs Image or CompressedImage, got {type(msg).__name__}")
    return _raw_to_bgr(msg)


def bgr8_fields(frame: np.ndarray) -> dict:
    """The fields of a ``sensor_msgs/Image`` (bgr8) holding ``frame`` (H, W, 3) uint8.

    ``data`` is a flat uint8 array; copy it into a message as the library
    wants (``bytes(...)`` for rclpy, the array itself for rosbags).
    """
    if not isinstance(frame, np.ndarray) or frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
        raise TypeError(f"frame must be an (H, W, 3) uint8 array, got "
                        f"{getattr(frame, 'dtype', type(frame).__name__)} {getattr(frame, 'shape', '')}")
    height, width = frame.shape[:2]
    return {"height": height, "width": width, "encoding": "bgr8", "is_bigendian": 0, "step": width * 3,
            "data": np.ascontiguousarray(frame).reshape(-1)}
