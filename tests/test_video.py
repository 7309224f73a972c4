"""Frame sources, output writers and the drawings of the detector's view."""

from __future__ import annotations

import json
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

import bbme
from bbme import video
from bbme.params import Params
from bbme.render import annotate, panel_shape, panels
from bbme.synthetic import SyntheticClip
from bbme.video import (CameraSource, ImageFolderSource, ImagePatternSource, InputError, IterableSource,
                        JsonLinesWriter, OutputError, PngFolderWriter, TruncatedInputError, VideoFileSource,
                        VideoFileWriter, check_output_path, open_source, open_writer)

from conftest import read_video, skip_without_data


@pytest.fixture(scope="module")
def clip():
    return list(SyntheticClip(12, height=96, width=128, seed=3))


def write_video(path, frames, fps=10.0):
    with VideoFileWriter(path, fps) as writer:
        for frame in frames:
            writer.write(frame)
    return path


# -- sources -----------------------------------------------------------------


def test_video_round_trip(tmp_path, clip):
    path = write_video(tmp_path / "c.mp4", clip, fps=12.5)
    source = open_source(path)
    assert isinstance(source, VideoFileSource)
    assert source.frame_count == 12 and source.fps == pytest.approx(12.5)
    with source:
        frames = list(source)
    assert len(frames) == 12 and source.frames_read == 12
    assert all(f.shape == (96, 128, 3) and f.dtype == np.uint8 for f in frames)
    # mp4v is lossy but close: the decoded clip still looks like the original.
    assert np.abs(frames[5].astype(int) - clip[5]).mean() < 12


def test_avi_writer_uses_mjpg(tmp_path, clip):
    path = write_video(tmp_path / "c.avi", clip)
    capture = cv2.VideoCapture(str(path))
    fourcc = int(capture.get(cv2.CAP_PROP_FOURCC))
    assert fourcc.to_bytes(4, "little") == b"MJPG"
    assert len(read_video(path)) == 12


def test_truncated_avi_yields_what_it_can_then_raises(tmp_path, clip):
    path = write_video(tmp_path / "c.avi", clip)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    source = open_source(path)
    assert source.frame_count == 12  # the header survives
    got = []
    with pytest.raises(TruncatedInputError, match=r"ended after \d+ of the 12 frames"):
        for frame in source:
            got.append(frame)
    assert 1 <= len(got) < 12 and source.frames_read == len(got)


def test_truncated_mp4_cannot_be_opened(tmp_path, clip):
    # OpenCV writes the mp4 index (moov) at the end; cutting it off leaves nothing to decode.
    path = write_video(tmp_path / "c.mp4", clip)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="cannot open video"):
        open_source(path)


def test_premature_end_tolerance():
    from bbme.sources.files import _premature_end

    assert not _premature_end(442, 443)  # a container's estimated count, one off
    assert not _premature_end(10, None)
    assert _premature_end(15, 30)
    assert _premature_end(780, 795) and not _premature_end(788, 795)


def make_bad_input(folder: Path, kind: str) -> Path:
    """An input of ``kind`` that cannot be opened, in ``folder``."""
    if kind == "missing":
        return folder / "missing.mp4"
    if kind == "random bytes":
        path = folder / "junk.mp4"
        path.write_bytes(np.random.default_rng(0).bytes(5000))
        return path
    if kind == "empty file":
        path = folder / "empty.mp4"
        path.write_bytes(b"")
        return path
    if kind == "folder without images":
        path = folder / "empty_dir"
        path.mkdir()
        (path / "readme.txt").write_text("no images here")
        return path
    if kind == "pattern in a missing folder":
        return folder / "nowhere" / "%05d.png"
    if kind == "pattern matching nothing":
        return folder / "%05d.png"
    raise AssertionError(kind)


@pytest.mark.parametrize("kind, pattern", [
    ("missing", "no such file"),
    ("random bytes", "cannot open video"),
    ("empty file", "cannot open video"),
    ("folder without images", "holds no images"),
    ("pattern in a missing folder", "no such folder"),
    ("pattern matching nothing", "no image matches"),
])
def test_unopenable_inputs(tmp_path, kind, pattern):
    with pytest.raises(InputError, match=pattern):
        open_source(make_bad_input(tmp_path, kind))


def test_image_folder_natural_order_and_errors(tmp_path, clip):
    for i in (1, 2, 10):
        cv2.imwrite(str(tmp_path / f"img{i}.png"), clip[i])
    (tmp_path / "notes.txt").write_text("not an image")
    source = open_source(tmp_path)
    assert isinstance(source, ImageFolderSource)
    assert [p.name for p in source.files] == ["img1.png", "img2.png", "img10.png"]
    frames = list(source)
    assert [np.array_equal(f, clip[i]) for f, i in zip(frames, (1, 2, 10))] == [True] * 3

    (tmp_path / "img11.png").write_bytes(b"\x89PNG broken")
    got = []
    with pytest.raises(InputError, match="cannot read image .*img11.png"):
        for frame in open_source(tmp_path):
            got.append(frame)
    assert len(got) == 3


def test_frames_of_another_size_are_rejected(tmp_path, clip):
    cv2.imwrite(str(tmp_path / "a0.png"), clip[0])
    cv2.imwrite(str(tmp_path / "a1.png"), clip[1][:64, :64])
    with pytest.raises(InputError, match="frame 1 is 64x64, but the first was 128x96"):
        list(open_source(tmp_path))


def test_printf_pattern(tmp_path, clip):
    for i in range(5):
        cv2.imwrite(str(tmp_path / f"{i:04d}.png"), clip[i])
    source = open_source(str(tmp_path / "%04d.png"))
    assert isinstance(source, ImagePatternSource)
    assert source.frame_count == 5 and source.fps is None
    frames = list(source)
    assert len(frames) == 5 and np.array_equal(frames[3], clip[3])


def test_grey_and_bgra_frames_become_bgr(clip):
    grey = cv2.cvtColor(clip[0], cv2.COLOR_BGR2GRAY)
    bgra = cv2.cvtColor(clip[1], cv2.COLOR_BGR2BGRA)
    frames = list(IterableSource([grey, bgra]))
    assert [f.shape for f in frames] == [(96, 128, 3)] * 2
    assert np.array_equal(frames[1], clip[1])
    with pytest.raises(InputError, match="frame 0 is not"):
        list(IterableSource([np.zeros((4, 4), np.float32)]))


def test_missing_camera():
    with pytest.raises(InputError, match="cannot open camera 99"):
        open_source("99")
    with pytest.raises(InputError, match="cannot open camera 98"):
        open_source(98)


class FakeCamera:
    """Stands in for cv2.VideoCapture(index): delivers ``frames`` frames, then fails."""

    def __init__(self, frames):
        self.left = frames
        self.released = False

    def isOpened(self):
        return True

    def get(self, prop):
        return 30.0 if prop == cv2.CAP_PROP_FPS else -1.0

    def read(self):
        if self.left == 0:
            return False, None
        self.left -= 1
        return True, np.zeros((48, 64, 3), np.uint8)

    def release(self):
        self.released = True


@pytest.mark.parametrize("frames, pattern", [(3, "camera 0 stopped delivering frames after 3 frames"),
                                             (0, "camera 0 opened but delivered no frame")])
def test_camera_that_stops_delivering(monkeypatch, frames, pattern):
    fake = FakeCamera(frames)
    monkeypatch.setattr(video.cv2, "VideoCapture", lambda index: fake)
    source = open_source(0)
    assert isinstance(source, CameraSource) and source.fps == 30.0 and source.frame_count is None
    got = []
    with pytest.raises(InputError, match=pattern):
        for frame in source:
            got.append(frame)
    assert len(got) == frames
    source.close()
    assert fake.released


def test_open_source_rejects_other_types():
    with pytest.raises(TypeError, match="spec"):
        open_source(True)
    with pytest.raises(TypeError, match="spec"):
        open_source(3.5)


@pytest.mark.parametrize("relative, frames", [
    ("davis2016/JPEGImages/480p/lucia/%05d.jpg", 70),
    ("intel_sample_videos/face-demographics-walking.gif", 35),
    ("fastmcd_woman/woman.mp4", 479),
])
def test_real_clips_are_read_whole(relative, frames):
    path = skip_without_data(relative)
    source = open_source(str(path))
    count = sum(1 for _ in source)  # a short read would raise TruncatedInputError
    assert count == frames == source.frame_count


# -- writers -----------------------------------------------------------------


def test_png_folder_writer(tmp_path, clip):
    folder = tmp_path / "panels"
    folder.mkdir()
    (folder / "frame_000099.png").write_bytes(b"stale")
    (folder / "keep.txt").write_text("not ours")
    writer = open_writer(folder, fps=10)
    assert isinstance(writer, PngFolderWriter)
    with writer:
        for i in (1, 2, 3):
            writer.write(clip[i], i)
        # Until the run ends the earlier output stays as it was; the new frames are staged, hidden.
        visible = sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))
        assert visible == ["frame_000099.png", "keep.txt"]
    assert sorted(p.name for p in folder.iterdir()) == [
        "frame_000001.png", "frame_000002.png", "frame_000003.png", "keep.txt"]
    assert np.array_equal(cv2.imread(str(folder / "frame_000002.png")), clip[2])
    # A folder that does not exist yet appears, whole, when the writer closes.
    new = tmp_path / "fresh"
    with open_writer(new, fps=10) as writer:
        writer.write(clip[0])
        assert not new.exists()
    assert [p.name for p in new.iterdir()] == ["frame_000000.png"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fresh", "panels"]
    # A writer that wrote nothing leaves the folder as it was.
    open_writer(folder, fps=10).close()
    assert len(list(folder.iterdir())) == 4


def test_writer_checks_frames(tmp_path, clip):
    with VideoFileWriter(tmp_path / "a.mp4", 10) as writer:
        writer.write(clip[0])
        with pytest.raises(ValueError, match="size 128x96"):
            writer.write(clip[1][:64])
        with pytest.raises(TypeError, match="frame"):
            writer.write(clip[1].astype(np.float32))
    assert len(read_video(tmp_path / "a.mp4")) == 1
    with pytest.raises(ValueError, match="fps"):
        VideoFileWriter(tmp_path / "b.mp4", 0)


def test_unwritable_video(tmp_path, clip):
    writer = VideoFileWriter(tmp_path / "missing" / "a.mp4", 10)
    with pytest.raises(OutputError, match="cannot write .*a.mp4: No such file"):
        writer.write(clip[0])
    writer.close()


def test_check_output_path(tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "adir.mp4").mkdir()
    assert check_output_path(tmp_path / "ok.mp4") == tmp_path / "ok.mp4"
    assert check_output_path(tmp_path / "pngs") == tmp_path / "pngs"
    cases = [
        (tmp_path / "missing" / "a.mp4", "folder .*missing does not exist"),
        (tmp_path / "file" / "a.mp4", "is not a folder"),
        (tmp_path / "a.txt", "unknown output type '.txt'"),
        (tmp_path / "adir.mp4", "it is a folder"),
        (tmp_path / "file", "it is a file, not a folder"),
    ]
    for path, pattern in cases:
        with pytest.raises(OutputError, match=pattern):
            check_output_path(path)


def test_json_lines_are_flushed_one_by_one(tmp_path):
    path = tmp_path / "f.jsonl"
    path.write_text("earlier run\n")
    writer = JsonLinesWriter(path)
    writer.write({"frame": 1, "obstacles": []})
    # Until close the earlier file stays; the lines so far are whole in the hidden partial file.
    assert path.read_text() == "earlier run\n"
    (partial,) = [p for p in tmp_path.iterdir() if p.name.startswith(".f.jsonl.")]
    assert [json.loads(line) for line in partial.read_text().splitlines()] == [{"frame": 1, "obstacles": []}]
    writer.write({"frame": 2})
    writer.close()
    assert len(path.read_text().splitlines()) == 2 and writer.lines_written == 2
    assert [p.name for p in tmp_path.iterdir()] == ["f.jsonl"]
    JsonLinesWriter(path).close()  # nothing written: the file stays as it was
    assert len(path.read_text().splitlines()) == 2
    with pytest.raises(OutputError, match="cannot write"):
        JsonLinesWriter(tmp_path / "missing" / "f.jsonl")


def test_video_appears_only_when_complete(tmp_path, clip):
    path = tmp_path / "a.avi"
    path.write_bytes(b"an earlier video")
    with VideoFileWriter(path, 10) as writer:
        for frame in clip[:4]:
            writer.write(frame)
        assert path.read_bytes() == b"an earlier video"
        (partial,) = [p for p in tmp_path.iterdir() if p.name.startswith(".a.avi.")]
        assert partial.suffix == ".avi"
    assert len(read_video(path)) == 4 and [p.name for p in tmp_path.iterdir()] == ["a.avi"]
    # Permissions are the usual ones (the umask's), not a temporary file's 0600.
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


# -- drawing -----------------------------------------------------------------


@pytest.fixture(scope="module")
def detected():
    """A generated frame, its result (the paper's rule, which reports from the first frame) with maps,
    and the detector's parameters."""
    frames = SyntheticClip(2, height=240, width=320, seed=1)
    det = bbme.Detector(backend="numpy", preset="paper", search_range=8)
    det.process(frames[0])
    result = det.process(frames[1])
    assert result.obstacles
    return frames[1], result, det.params


def test_annotate_draws_boxes_without_touching_the_input(detected):
    frame, result, _ = detected
    before = frame.copy()
    s = bbme.steer(result)
    image = annotate(frame, result, s)
    assert np.array_equal(frame, before)
    assert image.shape == frame.shape and image.dtype == np.uint8
    box = result.obstacles[0]
    mid_y = (box.y0 + box.y1) // 2
    # The box's left edge is drawn in red (B, G, R) = (40, 40, 230).
    assert tuple(image[mid_y, box.x0]) == (40, 40, 230)
    # Inside the box, away from its edges and labels, the frame is unchanged.
    cx = (box.x0 + box.x1) // 2
    assert np.array_equal(image[mid_y, cx], frame[mid_y, cx])
    grey = annotate(cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY), result)
    assert grey.shape == frame.shape
    with pytest.raises(ValueError, match="size"):
        annotate(frame[:100], result)


def test_panels_layout(detected):
    frame, result, params = detected
    image = panels(frame, result, params, bbme.steer(result), tile_width=160)
    assert image.shape == panel_shape(frame.shape, 160) == (240, 480, 3)
    tile_h, tile_w = 120, 160
    # (d) binary mask, bottom-left: white where a block is masked, black where not (below the caption).
    mask_tile = image[tile_h:, :tile_w]
    geometry = params.geometry(frame.shape)
    cell = geometry.block_size * geometry.scale * tile_w / frame.shape[1]
    rows, cols = np.nonzero(result.mask)
    unmasked = np.argwhere(~result.mask)
    for (r, c), want in ((rows[len(rows) // 2], cols[len(cols) // 2]), 255), (tuple(unmasked[-1]), 0):
        y, x = int((r + 0.5) * cell), int((c + 0.5) * cell)
        assert y > 20, "sample below the caption"
        assert tuple(mask_tile[y, x]) == (want,) * 3
    # (c) histogram, top-right: the threshold's bar is red.
    hist_tile = image[:tile_h, 2 * tile_w:]
    red = np.all(hist_tile == (40, 40, 230), axis=2)
    assert red.any()


def test_panels_need_maps(detected):
    frame, result, params = detected
    no_maps = bbme.Result(frame_index=1, histogram=result.histogram, threshold=result.threshold,
                          projection=result.projection, obstacles=result.obstacles, backend="numpy",
                          variant="reference", frame_shape=result.frame_shape)
    with pytest.raises(ValueError, match="maps=True"):
        panels(frame, no_maps, params)
    with pytest.raises(TypeError, match="params"):
        panels(frame, result, {"block_size": 8})
    assert isinstance(params, Params)
