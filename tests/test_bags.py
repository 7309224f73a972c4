"""Bags (ROS 2 mcap and sqlite3, ROS 1) written here with rosbags, read back through ``bbme detect``;
the ROS image decoding on every supported encoding."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

import bbme
from bbme.sources import BagSource, InputError, open_source
from bbme.sources.rosimage import ImageMessageError, bgr8_fields, message_to_bgr
from bbme.synthetic import SyntheticClip

from conftest import skip_unless_required

TOPIC = "/camera/image_raw"
T0 = 1_700_000_000_000_000_000  # header stamps of the first frame, ns
PERIOD = 50_000_000


@pytest.fixture(scope="module")
def frames():
    return list(SyntheticClip(10, height=120, width=160, seed=3))


def _ros2_store():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_HUMBLE)


def _image(store, frame, i, *, ros1=False, compressed=None, stamped=True):
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    stamp_ns = T0 + i * PERIOD if stamped else 0
    stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
    header = Header(seq=i, stamp=stamp, frame_id="camera") if ros1 else Header(stamp=stamp, frame_id="camera")
    if compressed:
        data = np.frombuffer(cv2.imencode("." + compressed, frame)[1].tobytes(), np.uint8)
        return store.types["sensor_msgs/msg/CompressedImage"](header=header, format=compressed, data=data)
    return store.types["sensor_msgs/msg/Image"](header=header, **bgr8_fields(frame))


def write_ros2_bag(path, frames, *, storage="mcap", topics=(TOPIC,), compressed=None, stamped=True):
    """A rosbag2 folder holding ``frames`` on each of ``topics`` (and one non-image topic)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    store = _ros2_store()
    msgtype = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        status = writer.add_connection("/status", "std_msgs/msg/String", typestore=store)
        conns = [writer.add_connection(t, msgtype, typestore=store) for t in topics]
        for i, frame in enumerate(frames):
            recorded = T0 + i * PERIOD + 7_000_000
            for conn in conns:
                msg = _image(store, frame, i, compressed=compressed, stamped=stamped)
                writer.write(conn, recorded, store.serialize_cdr(msg, msgtype))
            writer.write(status, recorded, store.serialize_cdr(store.types["std_msgs/msg/String"](data="ok"),
                                                               "std_msgs/msg/String"))
    return path


def write_ros1_bag(path, frames):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as writer:
        conn = writer.add_connection(TOPIC, "sensor_msgs/msg/Image", typestore=store)
        for i, frame in enumerate(frames):
            msg = _image(store, frame, i, ros1=True)
            writer.write(conn, T0 + i * PERIOD + 7_000_000, store.serialize_ros1(msg, "sensor_msgs/msg/Image"))
    return path


@pytest.fixture(autouse=True)
def _rosbags():
    try:
        import rosbags  # noqa: F401
    except ImportError:
        skip_unless_required("bags", "rosbags is not installed (pip install 'bbme[bags]')")


def detect(*args):
    return subprocess.run([sys.executable, "-m", "bbme", "detect", *map(str, args), "--backend", "numpy"],
                          capture_output=True, text=True, timeout=180)


def expected(frames, fps):
    det = bbme.Detector(backend="numpy", maps=False, fps=fps)
    out = []
    for frame in frames:
        result = det.process(frame)
        if result is not None:
            out.append({"frame": result.frame_index, "obstacles": [o.as_dict() for o in result.obstacles],
                        **result.steering.as_dict()})
    return out


def check(run, frames, *, stamps=None):
    assert run.returncode == 0, run.stderr
    records = [json.loads(line) for line in run.stdout.splitlines()]
    stamps = stamps or [T0 + i * PERIOD for i in range(len(frames))]
    # The frame rate the bag's stamps give (the source's own rule), which sets the detector's time baseline.
    fps = round((len(stamps) - 1) / ((stamps[-1] - stamps[0]) / 1e9), 3)
    want = expected(frames, fps)
    assert [{k: r[k] for k in want[0]} for r in records] == want
    assert [r["stamp_ns"] for r in records] == stamps[1:]


@pytest.mark.parametrize("storage, inner", [("mcap", False), ("mcap", True), ("sqlite3", False),
                                            ("sqlite3", True)], ids=["mcap-folder", "mcap-file", "db3-folder",
                                                                     "db3-file"])
def test_ros2_bag_through_detect(tmp_path, frames, storage, inner):
    bag = write_ros2_bag(tmp_path / "drive", frames, storage=storage)
    path = next(bag.glob("*.mcap" if storage == "mcap" else "*.db3")) if inner else bag
    check(detect(path, "--topic", TOPIC, "-j", "-"), frames)


def test_ros1_bag_with_its_only_image_topic(tmp_path, frames):
    bag = write_ros1_bag(tmp_path / "drive.bag", frames)
    run = detect(bag, "-j", "-")  # no --topic: the one image topic is used
    check(run, frames)
    assert "15 frames" not in run.stderr and "9 frames on numpy" in run.stderr


@pytest.mark.parametrize("fmt", ["jpeg", "png"])
def test_compressed_images(tmp_path, frames, fmt):
    bag = write_ros2_bag(tmp_path / "drive", frames, compressed=fmt)
    decoded = [cv2.imdecode(cv2.imencode("." + fmt, f)[1], cv2.IMREAD_COLOR) for f in frames]
    check(detect(bag, "-j", "-"), decoded)


def test_recording_time_where_the_header_has_no_stamp(tmp_path, frames):
    bag = write_ros2_bag(tmp_path / "drive", frames, stamped=False)
    source = open_source(bag)
    stamps = [stamp for _, stamp in source.frames_with_time()]
    assert stamps == [T0 + i * PERIOD + 7_000_000 for i in range(len(frames))]
    assert source.frames_read == len(frames) == source.frame_count and source.fps == pytest.approx(20, rel=0.01)
    source.close()


def test_topics_chosen_or_refused_with_one_clear_line(tmp_path, frames):
    two = write_ros2_bag(tmp_path / "two", frames[:3], topics=(TOPIC, "/camera2/image_raw"))
    run = detect(two)
    assert run.returncode == 1
    line = run.stderr.strip()
    assert "\n" not in line and "2 image topics" in line and "--topic" in line
    assert f"{TOPIC} (sensor_msgs/msg/Image)" in line and "/camera2/image_raw" in line
    for topic, words in ((TOPIC, None), ("/nonesuch", "has no topic /nonesuch"), ("/status", "not images")):
        if words is None:
            with BagSource(two, topic=topic) as source:
                assert len(list(source)) == 3
            continue
        run = detect(two, "--topic", topic)
        assert run.returncode == 1 and words in run.stderr and run.stderr.count("\n") == 1


def test_bag_without_images_and_topic_without_bag(tmp_path, frames):
    from rosbags.rosbag2 import Writer
    store = _ros2_store()
    with Writer(tmp_path / "empty", version=9) as writer:
        conn = writer.add_connection("/status", "std_msgs/msg/String", typestore=store)
        writer.write(conn, T0, store.serialize_cdr(store.types["std_msgs/msg/String"](data="x"),
                                                   "std_msgs/msg/String"))
    run = detect(tmp_path / "empty")
    assert run.returncode == 1 and "has no image topic" in run.stderr and "/status (std_msgs/msg/String)" in run.stderr
    with pytest.raises(InputError, match="applies only to bags"):
        open_source(tmp_path / "clip.mp4", topic=TOPIC)


def test_without_rosbags_the_error_says_what_to_install(tmp_path, frames, monkeypatch):
    bag = write_ros2_bag(tmp_path / "drive", frames[:2])
    for name in [m for m in sys.modules if m == "rosbags" or m.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rosbags", None)
    with pytest.raises(InputError, match=r"pip install 'bbme\[bags\]'"):
        open_source(bag)


# -- decoding ----------------------------------------------------------------


def raw(image, encoding, *, pad=0, bigendian=False, width=None):
    height, width = image.shape[0], width or image.shape[1]
    rows = image.reshape(height, -1)
    if pad:
        rows = np.hstack([rows, np.full((height, pad), 77, np.uint8)])
    return SimpleNamespace(height=height, width=width, encoding=encoding, is_bigendian=int(bigendian),
                           step=rows.shape[1], data=rows.tobytes())


@pytest.mark.parametrize("pad", [0, 5])
def test_every_encoding_decodes_to_bgr(frames, pad):
    bgr = frames[4]
    rgb, grey = bgr[..., ::-1].copy(), cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    cases = {
        "bgr8": (bgr, bgr), "rgb8": (rgb, bgr), "bgra8": (cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA), bgr),
        "rgba8": (cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA), bgr), "mono8": (grey, cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)),
    }
    for encoding, (data, want) in cases.items():
        got = message_to_bgr(raw(np.ascontiguousarray(data), encoding, pad=pad))
        assert got.shape == bgr.shape and got.dtype == np.uint8
        np.testing.assert_array_equal(got, want, err_msg=encoding)
    uyvy = np.random.default_rng(0).integers(0, 256, (8, 12, 2), dtype=np.uint8)
    np.testing.assert_array_equal(message_to_bgr(raw(uyvy, "yuv422", pad=pad)),
                                  cv2.cvtColor(uyvy, cv2.COLOR_YUV2BGR_UYVY))
    wide = (grey.astype(np.uint16) << 8) | 0x5A
    for bigendian in (False, True):
        data = wide.astype(">u2" if bigendian else "<u2").view(np.uint8).reshape(grey.shape[0], -1)
        got = message_to_bgr(raw(data, "mono16", pad=pad, bigendian=bigendian, width=grey.shape[1]))
        np.testing.assert_array_equal(got[..., 0], grey)


def test_bad_messages_say_why(frames):
    with pytest.raises(ImageMessageError, match="encoding '32FC1' is not supported"):
        message_to_bgr(raw(frames[0], "32FC1"))
    short = raw(frames[0], "bgr8")
    short.data = short.data[:100]
    with pytest.raises(ImageMessageError, match="holds 100 bytes"):
        message_to_bgr(short)
    with pytest.raises(ImageMessageError, match="cannot be decoded"):
        message_to_bgr(SimpleNamespace(format="jpeg", data=b"not a jpeg"))
    with pytest.raises(TypeError, match="msg must be"):
        message_to_bgr(object())
