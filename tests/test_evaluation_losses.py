"""Where the true boxes went: each fate from hand-made maps, then through the runner and the command line."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from bbme import Obstacle
from bbme.evaluation import Evaluation, evaluate
from bbme.evaluation.losses import FATES, LOSSES, fates
from bbme.evaluation.metrics import FrameRecord, count, rates
from bbme.evaluation.recordings import write_mot
from bbme.evaluation.sequence import TruthBox

from evaluation_helpers import clip_sequence, empty_sequence

pytestmark = pytest.mark.filterwarnings("ignore:bbme. backend='auto' found no GPU:RuntimeWarning")

CELL = 16  # block_size 8 at scale 2
GRID = (6, 10)  # 96 x 160 input pixels


def box(x0, x1, y0=0, y1=32, track=1):
    return TruthBox(track, x0, y0, x1, y1, "crossing")


def grid(*blocks):
    out = np.zeros(GRID, dtype=bool)
    for r, c in blocks:
        out[r, c] = True
    return out


def one_fate(truth, *, matched=(), detections=(), obstacles=(), mask=None, valid=None):
    return fates([truth], set(matched), detections=detections, obstacles=obstacles,
                 mask=grid() if mask is None else mask, valid=valid, cell=CELL, min_iou=0.3)[0]


def test_each_fate_is_the_first_stage_that_lost_the_box():
    walker = box(32, 64)  # block columns 2 and 3, rows 0 and 1
    assert one_fate(walker, matched={0}) == "reported"
    assert one_fate(walker, detections=[Obstacle(32, 0, 64, 32)]) == "unconfirmed"
    assert one_fate(walker, detections=[Obstacle(48, 0, 160, 32)]) == "misplaced"  # IoU 16 / 128
    assert one_fate(walker, obstacles=[Obstacle(0, 0, 40, 32)]) == "misplaced"
    assert one_fate(walker, mask=grid((1, 3)), valid=grid((1, 3))) == "few moving"
    assert one_fate(walker, mask=grid((1, 4)), valid=grid((1, 3))) == "background"  # its moving block is beside it
    assert one_fate(walker, valid=grid((5, 2))) == "no confident"  # a confident block below it
    assert one_fate(walker) == "no confident"
    # Without match confidence (the paper's rule) there is no "background": nothing under the box moved.
    assert one_fate(walker, mask=grid((0, 2))) == "few moving"
    assert one_fate(walker, mask=grid((0, 5))) == "no confident"
    assert LOSSES == FATES[1:] and len(set(FATES)) == len(FATES)


def test_a_block_is_under_a_box_when_its_cell_overlaps_it():
    edge = box(47, 48, y0=33, y1=34)  # one pixel of block (2, 2)
    assert one_fate(edge, valid=grid((2, 2))) == "background"
    assert one_fate(edge, valid=grid((2, 3))) == "no confident"
    beyond = box(150, 200, y0=90, y1=130)  # partly outside the grid
    assert one_fate(beyond, valid=grid((5, 9))) == "background"


def test_one_fate_per_box_in_order_and_bad_maps_named():
    truth = [box(0, 16, track=1), box(64, 96, track=2)]
    assert fates(truth, {1}, detections=[], obstacles=[], mask=grid(), valid=grid((0, 0)), cell=CELL,
                 min_iou=0.3) == ("background", "reported")
    assert fates([], set(), detections=[], obstacles=[], mask=grid(), valid=None, cell=CELL, min_iou=0.3) == ()
    with pytest.raises(ValueError, match="cell must be an int >= 1, got 0"):
        fates(truth, set(), detections=[], obstacles=[], mask=grid(), valid=None, cell=0, min_iou=0.3)
    with pytest.raises(ValueError, match="mask must be a 2-D bool array, got int32"):
        fates(truth, set(), detections=[], obstacles=[], mask=np.zeros(GRID, np.int32), valid=None, cell=CELL,
              min_iou=0.3)
    with pytest.raises(ValueError, match=r"valid must have the mask's shape \(6, 10\)"):
        fates(truth, set(), detections=[], obstacles=[], mask=grid(), valid=np.zeros((2, 2), bool), cell=CELL,
              min_iou=0.3)


def test_counts_pool_fates_and_check_their_number():
    truth = (box(0, 16), box(64, 96, track=2))
    records = [FrameRecord(1, truth, (), "stop", "stop", 0.01, ("background", "few moving")),
               FrameRecord(2, truth, (), "stop", "stop", 0.01, ("background", "reported"))]
    c = count(records, fps=10.0, frame_width=160)
    assert c.fates == {"background": 2, "few moving": 1, "reported": 1}
    assert rates(c)["fates"] == {"background": 0.5, "few moving": 0.25, "reported": 0.25}
    assert rates(count(records[:1], fps=10.0, frame_width=160) + c)["fates"]["background"] == pytest.approx(0.5)
    assert rates(count([FrameRecord(1, truth, (), "stop", "stop", 0.01)], fps=10.0, frame_width=160))["fates"] is None
    with pytest.raises(ValueError, match="frame 1: 1 fates for 2 true boxes"):
        count([FrameRecord(1, truth, (), "stop", "stop", 0.01, ("reported",))], fps=10.0, frame_width=160)


@pytest.fixture(scope="module")
def sequences():
    return [clip_sequence("walkers", frames=10), empty_sequence("empty")]


@pytest.fixture(scope="module")
def with_losses(sequences):
    return evaluate({"paper": {"preset": "paper", "backend": "numpy"},
                     "default": {"preset": "default", "backend": "numpy"}}, sequences, progress=False, losses=True)


def test_the_runner_gives_every_true_box_a_fate_and_reported_is_the_recall(with_losses, sequences):
    for run in with_losses.runs:
        for record in run.records:
            assert len(record.fates) == len(record.truth) and set(record.fates) <= set(FATES)
        pooled = sum(r.counts.fates.get("reported", 0) for r in with_losses.runs if r.configuration == run.configuration)
        matched = sum(r.counts.matched for r in with_losses.runs if r.configuration == run.configuration)
        assert pooled == matched
    paper, default = (with_losses.overall[name]["pooled"]["fates"] for name in ("paper", "default"))
    assert sum(paper.values()) == pytest.approx(1.0) and sum(default.values()) == pytest.approx(1.0)
    assert "background" not in paper  # the paper's rule has no confidence map
    assert with_losses.settings["losses"] is True


def test_recording_fates_changes_no_reported_box(with_losses, sequences):
    plain = evaluate({"paper": {"preset": "paper", "backend": "numpy"},
                      "default": {"preset": "default", "backend": "numpy"}}, sequences, progress=False)
    for a, b in zip(plain.runs, with_losses.runs):
        assert [r.reported for r in a.records] == [r.reported for r in b.records]
        assert [r.decision for r in a.records] == [r.decision for r in b.records]
        assert all(r.fates == () for r in a.records)
    assert plain.overall["paper"]["pooled"]["fates"] is None


def test_fates_survive_the_json_round_trip(with_losses, sequences, tmp_path):
    data = json.loads(with_losses.write_json(tmp_path / "e.json").read_text())
    assert data["runs"][0]["records"][0]["fates"]
    assert Evaluation.from_dict(data).to_dict() == data
    with pytest.raises(TypeError, match="losses must be a bool, got str 'yes'"):
        evaluate(["paper"], sequences, losses="yes", progress=False)


def test_the_command_prints_and_writes_the_table(tmp_path):
    folder = write_mot(clip_sequence("walkers", frames=8, height=120, width=160), tmp_path / "walkers")
    md = tmp_path / "report.md"
    done = subprocess.run([sys.executable, "-m", "bbme", "evaluate", str(folder), "--config", "default", "--losses",
                           "--markdown", str(md), "--no-progress"], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr
    header = next(line for line in done.stdout.splitlines() if line.startswith("configuration    true boxes"))
    assert header.split()[2:4] == ["boxes", "reported"]
    row = next(line for line in done.stdout.splitlines()[done.stdout.splitlines().index(header):]
               if line.startswith("default"))
    shares = [float(v) for v in row.split()[2:]]
    assert len(shares) == len(FATES) and sum(shares) == pytest.approx(1.0, abs=0.03)
    assert "## Where the true boxes went" in md.read_text()
