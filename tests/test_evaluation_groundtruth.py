"""Ground-truth readers on tiny files: MOTChallenge, labels, OTB, DAVIS masks, layouts on disk."""

from __future__ import annotations

import warnings

import cv2
import numpy as np
import pytest

from bbme.evaluation.groundtruth import (GroundTruthError, mask_to_box, read_davis_masks, read_labels, read_mot_gt,
                                         read_otb_gt)
from bbme.evaluation.labels import derive_labels
from bbme.evaluation.recordings import load_sequence, write_mot
from bbme.evaluation.sequence import TruthBox

from evaluation_helpers import clip_sequence


def write(path, text):
    path.write_text(text)
    return path


def test_mot_rows_filtered_converted_and_clipped(tmp_path):
    gt = write(tmp_path / "gt.txt", "\n".join([
        "1,1,11,21,30,40,1,1,1",          # 1-based corner: x0 = 10, x1 = 40
        "1,2,1,1,5,5,0,1,1",              # conf 0: ignored
        "2,1,12.4,21,30,40,1,1,0.5",      # rounded: x0 = 11
        "2,3,50,50,10,10,1,7,1",          # static person: dropped
        "2,4,60,60,10,10,1,1,0",          # fully occluded: dropped
        "3,1,-9,1,20,10",                 # six fields; clipped at the left edge
        "3,5,200,1,20,10,1,-1,1,extra",   # wholly outside the 100-wide frame: dropped
        "",
    ]))
    truth = read_mot_gt(gt, frame_count=3, frame_size=(80, 100))
    assert truth == {
        0: [TruthBox(1, 10, 20, 40, 60)],
        1: [TruthBox(1, 11, 20, 41, 60)],
        2: [TruthBox(1, 0, 0, 10, 10)],
    }


@pytest.mark.parametrize("line, message", [
    ("1,1,10,10,5", "expected at least 6 comma-separated fields"),
    ("1,1,ten,10,5,5", "bb_left must be a number, got 'ten'"),
    ("1,1,10,10,0,5", "bb_width and bb_height must be positive"),
    ("0,1,10,10,5,5", "frame numbers start at 1, got 0"),
    ("1.5,1,10,10,5,5", "frame must be a whole number"),
    ("9,1,10,10,5,5", "frame 9 is past the sequence's 3 frames"),
    ("1,1,10,10,5,5,1,x", "class must be a number"),
    ("1,1,nan,10,5,5", "bb_left must be finite"),
])
def test_mot_malformed_lines_name_file_and_line(tmp_path, line, message):
    gt = write(tmp_path / "gt.txt", "1,7,1,1,4,4\n" + line + "\n")
    with pytest.raises(GroundTruthError, match=message) as info:
        read_mot_gt(gt, frame_count=3)
    assert f"{gt}:2:" in str(info.value)


def test_mot_duplicate_box_and_missing_file(tmp_path):
    gt = write(tmp_path / "gt.txt", "1,1,1,1,4,4\n1,1,2,2,4,4\n")
    with pytest.raises(GroundTruthError, match=r"gt.txt:2: a second box for id 1 in frame 1"):
        read_mot_gt(gt)
    with pytest.raises(GroundTruthError, match="no such ground-truth file"):
        read_mot_gt(tmp_path / "absent.txt")


def test_labels_per_track_and_per_frame(tmp_path):
    path = write(tmp_path / "labels.txt", "# id,label\n1,approaching\n2, crossing\n3,2,receding\n4,2,\n")
    assert read_labels(path) == {1: "approaching", 2: "crossing", (2, 2): "receding", (3, 2): ""}


@pytest.mark.parametrize("text, message", [
    ("1,walking\n", "label must be one of"),
    ("1\n", "expected 'id,label' or 'frame,id,label'"),
    ("1,crossing\n1,receding\n", "a second label for id 1"),
    ("x,crossing\n", "id must be a number"),
])
def test_labels_malformed(tmp_path, text, message):
    path = write(tmp_path / "labels.txt", text)
    with pytest.raises(GroundTruthError, match=message):
        read_labels(path)


def test_otb_separators_absent_frames_and_convention(tmp_path):
    gt = write(tmp_path / "groundtruth_rect.txt", "11,21,30,40\n12\t21\t30\t40\n0,0,0,0\nNaN,NaN,NaN,NaN\n"
                                                  "1 1 5 5\n")
    truth = read_otb_gt(gt, frame_count=5, frame_size=(100, 100), label="crossing")
    assert truth == {0: [TruthBox(1, 10, 20, 40, 60, "crossing")], 1: [TruthBox(1, 11, 20, 41, 60, "crossing")],
                     4: [TruthBox(1, 0, 0, 5, 5, "crossing")]}


def test_otb_malformed(tmp_path):
    gt = write(tmp_path / "groundtruth_rect.txt", "1,1,5,5\n1,1,5\n")
    with pytest.raises(GroundTruthError, match=r"groundtruth_rect.txt:2: expected 4 fields"):
        read_otb_gt(gt)
    gt = write(tmp_path / "groundtruth_rect.txt", "1,1,5,5\n1,1,5,5\n")
    with pytest.raises(GroundTruthError, match="has 2 box lines for 3 frames"):
        read_otb_gt(gt, frame_count=3)
    with pytest.raises(GroundTruthError, match="frame 2 is past the sequence's 1 frames"):
        read_otb_gt(gt, frame_count=1)


def test_mask_to_box_drops_a_speck_and_keeps_large_parts():
    mask = np.zeros((120, 160), np.uint8)
    mask[20:100, 40:80] = 255          # the object: 3200 pixels
    mask[5:7, 150:152] = 255           # a speck of 4 pixels (0.1 %)
    assert mask_to_box(mask) == (40, 20, 80, 100)
    assert mask_to_box(mask, min_fraction=0.0) == (40, 5, 152, 100)
    mask[30:60, 100:110] = 255         # a separate limb of 300 pixels (8 %) is kept
    assert mask_to_box(mask) == (40, 20, 110, 100)
    assert mask_to_box(np.zeros((10, 10), np.uint8)) is None
    assert mask_to_box(np.pad(np.ones((3, 4), bool), 2)) == (2, 2, 6, 5)
    with pytest.raises(TypeError, match="mask must be a 2-D numpy array"):
        mask_to_box(np.zeros((4, 4, 3), np.uint8))


def _write_masks(folder, masks):
    folder.mkdir(parents=True)
    for i, mask in enumerate(masks):
        cv2.imwrite(str(folder / f"{i:05d}.png"), mask)


def test_davis_masks_one_box_per_frame(tmp_path):
    masks = [np.zeros((48, 64), np.uint8) for _ in range(3)]
    masks[0][10:20, 5:15] = 255
    masks[2][0:48, 30:64] = 255
    _write_masks(tmp_path / "m", masks)
    truth = read_davis_masks(tmp_path / "m", frame_count=3, frame_size=(48, 64), label="crossing")
    assert truth == {0: [TruthBox(1, 5, 10, 15, 20, "crossing")], 2: [TruthBox(1, 30, 0, 64, 48, "crossing")]}
    with pytest.raises(GroundTruthError, match="has 3 masks for 4 frames"):
        read_davis_masks(tmp_path / "m", frame_count=4)
    with pytest.raises(GroundTruthError, match="mask is 64x48, the frames are 80x48"):
        read_davis_masks(tmp_path / "m", frame_size=(48, 80))
    (tmp_path / "m" / "00001.png").rename(tmp_path / "m" / "00007.png")
    with pytest.raises(GroundTruthError, match="without gaps; expected number 1"):
        read_davis_masks(tmp_path / "m")


def _track(boxes):
    return {i: [TruthBox(1, *box)] for i, box in enumerate(boxes)}


def test_derived_labels_follow_the_documented_rule():
    frames = range(10)
    growing = _track([(100 - 2 * i, 50, 120 + 2 * i, 150) for i in frames])      # width 20 -> 56 in 10 frames
    shrinking = _track([(100 + 2 * i, 50, 160 - 2 * i, 150) for i in frames])
    crossing = _track([(20 + 5 * i, 50, 40 + 5 * i, 150) for i in frames])       # 0.25 widths a frame
    still = _track([(100 + (i % 2), 50, 120 + (i % 2), 150) for i in frames])
    short = _track([(100, 50, 120, 150), (150, 50, 170, 150)])
    labels = [derive_labels(t, fps=10, frame_width=320)[1] for t in (growing, shrinking, crossing, still, short)]
    assert labels == ["approaching", "receding", "crossing", "", ""]


def test_write_mot_reads_back_to_the_same_truth(tmp_path):
    sequence = clip_sequence("walkers", frames=6, height=120, width=160)
    folder = write_mot(sequence, tmp_path / "walkers")
    assert sorted(p.name for p in (folder / "img1").iterdir())[:2] == ["000001.png", "000002.png"]
    back = load_sequence(folder)
    assert back.name == "walkers" and back.frame_count == 6 and back.fps == 24.0
    assert back.truth == {i: list(b) for i, b in sequence.truth.items()}
    assert back.info["labels"].endswith("labels.txt")
    frames = list(back.frames())
    assert len(frames) == 6 and np.array_equal(frames[3], list(sequence.frames())[3])
    with pytest.raises(ValueError, match="folder must be absent or an empty folder"):
        write_mot(sequence, folder)


def test_mot_folder_checks_seqinfo(tmp_path):
    folder = write_mot(clip_sequence("s", frames=4, height=64, width=96), tmp_path / "s")
    ini = folder / "seqinfo.ini"
    ini.write_text(ini.read_text().replace("seqLength=4", "seqLength=5"))
    with pytest.raises(GroundTruthError, match="seqLength is 5 but .* holds 4 frames"):
        load_sequence(folder)
    ini.write_text("no section\n")
    with pytest.raises(GroundTruthError, match="seqinfo.ini: not an ini file"):
        load_sequence(folder)


def test_truth_beside_a_video_and_an_image_folder(tmp_path):
    sequence = clip_sequence("c", frames=5, height=64, width=96, labels=())
    video = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 12.0, (96, 64))
    for frame in sequence.frames():
        writer.write(frame)
    writer.release()
    write(tmp_path / "clip.gt.txt", "2,4,11,11,20,30\n")
    write(tmp_path / "clip.labels.txt", "4,receding\n")
    loaded = load_sequence(video)
    assert loaded.name == "clip" and loaded.frame_count == 5 and loaded.fps == pytest.approx(12.0)
    assert loaded.truth == {1: [TruthBox(4, 10, 10, 30, 40, "receding")]}

    images = tmp_path / "frames"
    images.mkdir()
    for i, frame in enumerate(sequence.frames()):
        cv2.imwrite(str(images / f"{i}.png"), frame)
    write(tmp_path / "frames.gt.txt", "5,1,1,1,10,10\n")
    with pytest.warns(RuntimeWarning, match="declares no frame rate; assuming 25 fps"):
        loaded = load_sequence(images)
    assert loaded.fps == 25.0 and loaded.truth == {4: [TruthBox(1, 0, 0, 10, 10)]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_sequence(images, fps=10).fps == 10.0


def test_otb_and_davis_folders_are_recognised(tmp_path):
    sequence = clip_sequence("o", frames=3, height=48, width=64)
    otb = tmp_path / "Walk"
    (otb / "img").mkdir(parents=True)
    for i, frame in enumerate(sequence.frames(), start=1):
        cv2.imwrite(str(otb / "img" / f"{i:04d}.jpg"), frame)
    write(otb / "groundtruth_rect.txt", "1,1,10,10\n2,1,10,10\n3,1,10,10\n")
    loaded = load_sequence(otb, fps=30)
    assert loaded.info["format"] == "OTB" and loaded.frame_count == 3 and len(loaded.truth) == 3

    davis = tmp_path / "DAVIS"
    (davis / "JPEGImages" / "480p" / "walk").mkdir(parents=True)
    for i, frame in enumerate(sequence.frames()):
        cv2.imwrite(str(davis / "JPEGImages" / "480p" / "walk" / f"{i:05d}.jpg"), frame)
    mask = np.zeros((48, 64), np.uint8)
    mask[10:30, 20:40] = 255
    _write_masks(davis / "Annotations" / "480p" / "walk", [mask] * 3)
    loaded = load_sequence(davis / "JPEGImages" / "480p" / "walk")
    assert loaded.info["format"] == "DAVIS" and loaded.fps == 24.0
    assert loaded.truth[2] == [TruthBox(1, 20, 10, 40, 30, "")]


def test_unknown_layout_says_what_was_looked_for(tmp_path):
    (tmp_path / "plain").mkdir()
    with pytest.raises(GroundTruthError, match=r"no ground truth found; expected a MOTChallenge folder"):
        load_sequence(tmp_path / "plain")
    with pytest.raises(GroundTruthError, match="no such file or folder"):
        load_sequence(tmp_path / "absent")


def test_a_cvat_class_list_in_labels_txt_is_recognised(tmp_path):
    # CVAT's MOT export writes class names to gt/labels.txt, and class ids that index them.
    folder = write_mot(clip_sequence("cvat", frames=4, height=64, width=96, labels=()), tmp_path / "cvat")
    write(folder / "gt" / "labels.txt", "cat\ndog\nperson\n")
    write(folder / "gt" / "gt.txt", "".join(f"{f},1,{10 + 8 * f},11,20,30,1,3,1\n" for f in range(1, 5)))
    loaded = load_sequence(folder)
    assert [b.label for i in range(4) for b in loaded.boxes(i)] == ["crossing"] * 4  # derived, class 3 kept


def test_per_box_labels_in_the_folder_s_labels_txt(tmp_path):
    folder = write_mot(clip_sequence("per-box", frames=3, height=64, width=96, labels=()), tmp_path / "per-box")
    write(folder / "gt" / "gt.txt", "1,1,11,11,20,30,1,1,1\n2,1,13,11,20,30,1,1,1\n3,1,15,11,20,30,1,1,1\n")
    write(folder / "labels.txt", "1,1,crossing\n2,1,approaching\n3,1,\n")
    loaded = load_sequence(folder)
    assert [loaded.boxes(i)[0].label for i in range(3)] == ["crossing", "approaching", ""]
    assert loaded.info["labels"] == str(folder / "labels.txt")
