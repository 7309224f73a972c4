"""``bbme evaluate`` run for real, in a subprocess, on sequences written to disk."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import cv2
import pytest

from bbme.evaluation.recordings import write_mot
from bbme.evaluation.timeline import timeline_size

from evaluation_helpers import clip_sequence, empty_sequence


def bbme_evaluate(*args, env=None, timeout=240) -> subprocess.CompletedProcess:
    environment = {k: v for k, v in os.environ.items() if k != "BBME_DATA"}
    environment.update(env or {})
    return subprocess.run([sys.executable, "-m", "bbme", "evaluate", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=environment)


def one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip() and not line.startswith("bbme: warning:")]
    assert len(lines) == 1, f"expected one error line on stderr, got {lines}"
    assert lines[0].startswith("bbme: ") and "Traceback" not in stderr
    return lines[0]


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("sequences")
    return [write_mot(clip_sequence("walkers", frames=8, height=120, width=160), root / "walkers"),
            write_mot(empty_sequence("empty", frames=6), root / "empty")]


def test_writes_json_markdown_and_timelines(folders, tmp_path):
    out = tmp_path / "out.json"
    md = tmp_path / "report.md"
    timelines = tmp_path / "timelines"
    done = bbme_evaluate(*folders, "--config", "paper", "--config", "dis-paper", "--json", out, "--markdown", md,
                         "--timelines", timelines, "--per-sequence", "--no-progress")
    assert done.returncode == 0, done.stderr
    assert all(line.startswith("bbme: warning:") for line in done.stderr.splitlines())
    table = done.stdout.splitlines()
    assert table[0].split()[:3] == ["configuration", "seqs", "recall"]
    assert [line.split()[0] for line in table[2:4]] == ["paper", "dis-paper"]
    assert sum(line.startswith(("walkers", "empty")) for line in table) == 4  # --per-sequence rows
    assert f"wrote {out} (JSON), {md} (Markdown), 2 timelines in {timelines}" in done.stdout

    data = json.loads(out.read_text())
    assert [(r["configuration"], r["sequence"]) for r in data["runs"]] == [
        ("paper", "walkers"), ("paper", "empty"), ("dis-paper", "walkers"), ("dis-paper", "empty")]
    assert [len(r["records"]) for r in data["runs"]] == [7, 5, 7, 5]
    assert data["runs"][2]["backend"] == "opencv-dis"
    assert data["sequences"]["walkers"]["info"]["format"] == "MOTChallenge"
    text = md.read_text()
    assert "## Overall (mean over sequences, each counting once)" in text and "| dis-paper " in text
    assert "## Per sequence" in text
    image = cv2.imread(str(timelines / "timeline-walkers.png"))
    assert image.shape == (*timeline_size(8, 2), 3)


@pytest.mark.parametrize("args, status, message", [
    (["--config", "nope"], 2, "--config: configuration must be one of"),
    (["--config", "default:spread=2"], 2, "--config: configuration 'default:spread=2': 'spread' is not a preset"),
    (["--config", "default:hold=0"], 2, "hold must be"),
    (["--max-frames", "1"], 2, "--max-frames must be >= 2"),
    (["--path-width", "0"], 2, "--path-width must be in"),
    (["--backend", "cuda-magic"], 2, "--backend must be 'auto' or start with one of"),
    (["--data", "/no/such/folder"], 1, "--data must name a folder"),
])
def test_bad_arguments_give_one_line(folders, args, status, message):
    done = bbme_evaluate(folders[0], "--no-progress", *args)
    assert done.returncode == status, done.stderr
    assert message in one_error_line(done.stderr)


def test_a_configuration_with_settings_changed_runs_under_its_own_name(folders, tmp_path):
    out = tmp_path / "tuned.json"
    done = bbme_evaluate(folders[0], "--no-progress", "--config", "default", "--config", "default:hold=1,spreads=2",
                         "--json", out)
    assert done.returncode == 0, done.stderr
    report = json.loads(out.read_text())
    assert list(report["overall"]) == ["default", "default:hold=1,spreads=2"]
    tuned = report["configurations"]["default:hold=1,spreads=2"]["detector"]["preset"]
    assert (tuned["hold"], tuned["spreads"], tuned["min_residual"]) == (1, 2.0, 1.5)


def test_missing_or_malformed_sequence_gives_one_line(folders, tmp_path):
    done = bbme_evaluate(tmp_path / "absent", "--no-progress")
    assert done.returncode == 1 and "no such file or folder" in one_error_line(done.stderr)
    broken = tmp_path / "broken"
    (broken / "gt").mkdir(parents=True)
    (broken / "img1").mkdir()
    cv2.imwrite(str(broken / "img1" / "000001.png"), next(clip_sequence("x", frames=2).frames()))
    (broken / "gt" / "gt.txt").write_text("1,1,1,1,4\n")
    done = bbme_evaluate(broken, "--no-progress")
    assert done.returncode == 1 and "gt.txt:1: expected at least 6" in one_error_line(done.stderr)


def test_never_overwrites_an_input(folders, tmp_path):
    gt = folders[0] / "gt" / "gt.txt"
    before = gt.read_text()
    done = bbme_evaluate(folders[0], "--no-progress", "--json", gt)
    assert done.returncode == 1 and "would overwrite an input" in one_error_line(done.stderr)
    done = bbme_evaluate(folders[0], "--no-progress", "--timelines", folders[0] / "img1")
    assert done.returncode == 1 and "would overwrite an input" in one_error_line(done.stderr)
    assert gt.read_text() == before and len(list((folders[0] / "img1").iterdir())) == 8
    done = bbme_evaluate(folders[0], "--no-progress", "--json", tmp_path / "no" / "x.json")
    assert done.returncode == 1 and "folder" in one_error_line(done.stderr)


def test_default_run_is_the_small_generated_suite(folders):
    done = bbme_evaluate("--no-progress", "--max-frames", "3", "--config", "paper")
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[2].split()[0] == "paper"


def test_list():
    done = bbme_evaluate("--list")
    assert done.returncode == 0 and "dis-paper" in done.stdout and "Crossing" in done.stdout


def test_the_real_clips_of_the_data_folder(shared_data, tmp_path):
    out = tmp_path / "real.json"
    done = bbme_evaluate("--data", shared_data, "--max-frames", "3", "--config", "paper", "--no-progress",
                         "--json", out)
    assert done.returncode == 0, done.stderr
    data = json.loads(out.read_text())
    assert list(data["sequences"]) == ["lucia", "hike", "rollerblade", "scooter-black", "dance-jump", "car-shadow",
                                       "dog", "Crossing"]
    assert all(len(r["records"]) == 2 for r in data["runs"])
    assert set(data["overall"]["paper"]["by_kind"]) == {"real"}


def test_a_data_folder_with_some_clips_runs_those_and_says_so(shared_data, tmp_path):
    data = tmp_path / "data"
    (data / "opentracker").mkdir(parents=True)
    (data / "opentracker" / "Crossing").symlink_to(shared_data / "opentracker" / "Crossing")
    done = bbme_evaluate("--data", data, "--max-frames", "3", "--config", "paper", "--no-progress",
                         "--per-sequence")
    assert done.returncode == 0, done.stderr
    notes = [line for line in done.stderr.splitlines() if not line.startswith("bbme: warning:")]
    assert len(notes) == 1 and "lacks 7 of the real clips" in notes[0] and "running the 1 it holds" in notes[0]
    assert sum(line.startswith("Crossing") for line in done.stdout.splitlines()) == 1
    empty = tmp_path / "empty"
    empty.mkdir()
    done = bbme_evaluate("--data", empty, "--no-progress")
    assert done.returncode == 1 and "nothing to evaluate" in done.stderr.splitlines()[-1]
