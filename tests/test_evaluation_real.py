"""The annotated real clips of the shared data folder (skipped with a reason where it is absent)."""

from __future__ import annotations

import pytest

from bbme.evaluation import evaluate
from bbme.evaluation.real import CATALOGUE, data_folder, present_clips, real_sequences
from bbme.evaluation.runner import first_frames
from bbme.evaluation.sequence import TruthBox

FRAMES = {"lucia": 70, "hike": 80, "rollerblade": 35, "scooter-black": 43, "dance-jump": 60, "car-shadow": 40,
          "dog": 60, "Crossing": 120}


def test_lucia_and_crossing_load_with_every_box(shared_data):
    lucia, crossing = real_sequences(shared_data, names=["lucia", "Crossing"])
    assert (lucia.frame_count, len(lucia.truth), lucia.fps, lucia.camera) == (70, 70, 24.0, "follow")
    assert lucia.boxes(0) == [TruthBox(1, 275, 84, 377, 432, "followed")]
    assert (crossing.frame_count, len(crossing.truth), crossing.fps, crossing.camera) == (120, 120, 30.0, "static")
    # groundtruth_rect.txt's first line is 205,151,17,50 (1-based corner).
    assert crossing.boxes(0) == [TruthBox(1, 204, 150, 221, 200, "crossing")]
    assert "CC BY-NC 4.0" in lucia.info["licence"] and "GPL-3.0" in crossing.info["licence"]
    frames = list(first_frames(crossing, 3).frames())
    assert len(frames) == 3 and frames[0].shape == (240, 360, 3)


def test_the_whole_catalogue_is_there(shared_data):
    sequences = real_sequences(shared_data)
    assert {s.name: s.frame_count for s in sequences} == FRAMES
    assert all(s.kind == "real" and all(len(s.boxes(i)) == 1 for i in range(s.frame_count)) for s in sequences)
    assert [c.name for c in CATALOGUE] == list(FRAMES) == present_clips(shared_data)


@pytest.mark.filterwarnings("ignore:bbme. backend='auto' found no GPU:RuntimeWarning")
def test_a_few_frames_evaluate(shared_data):
    sequences = [first_frames(s, 4) for s in real_sequences(shared_data, names=["lucia", "Crossing"])]
    evaluation = evaluate(["paper"], sequences, progress=False)
    assert [len(r.records) for r in evaluation.runs] == [3, 3]
    assert set(evaluation.overall["paper"]["by_camera"]) == {"follow", "static"}


def test_data_folder_from_the_option_then_the_environment(tmp_path, monkeypatch):
    monkeypatch.delenv("BBME_DATA", raising=False)
    assert data_folder() is None
    monkeypatch.setenv("BBME_DATA", str(tmp_path))
    assert data_folder() == tmp_path
    assert data_folder(tmp_path / "..") == tmp_path / ".."
    monkeypatch.setenv("BBME_DATA", str(tmp_path / "absent"))
    with pytest.raises(ValueError, match="BBME_DATA must name a folder"):
        data_folder()
    assert present_clips(tmp_path) == []
    with pytest.raises(ValueError, match="names must be clips of the catalogue"):
        real_sequences(tmp_path, names=["nope"])
