"""The runner on short generated sequences: records complete, numbers in range, JSON round trip."""

from __future__ import annotations

import json
import math

import pytest

import bbme
from bbme.evaluation import Evaluation, evaluate
from bbme.evaluation.configs import CONFIGURATIONS, Configuration, resolve_configurations, with_backend
from bbme.evaluation.runner import first_frames
from bbme.evaluation.sequence import Sequence
from bbme.video import InputError

from evaluation_helpers import clip_sequence, empty_sequence

# "paper" runs on backend="auto", which says once that it found no GPU on a CPU-only machine.
pytestmark = pytest.mark.filterwarnings("ignore:bbme. backend='auto' found no GPU:RuntimeWarning")


@pytest.fixture(scope="module")
def sequences():
    return [clip_sequence("two-walkers", frames=10),
            clip_sequence("static-camera", frames=8, pan=0, seed=4, camera="static"),
            empty_sequence("no-walkers")]


@pytest.fixture(scope="module")
def evaluation(sequences):
    return evaluate(["paper"], sequences, progress=False)


def test_one_record_per_frame_none_dropped_or_duplicated(evaluation, sequences):
    assert [(r.configuration, r.sequence) for r in evaluation.runs] == [("paper", s.name) for s in sequences]
    for run, sequence in zip(evaluation.runs, sequences):
        assert [r.frame for r in run.records] == list(range(1, sequence.frame_count))
        for record in run.records:
            assert list(record.truth) == sequence.boxes(record.frame)
            assert record.decision in {"straight", "left", "right", "stop"}
            assert record.time_s > 0


def test_records_hold_what_the_detector_reports(evaluation, sequences):
    det = bbme.Detector(preset="paper", maps=False)
    run = evaluation.run("paper", "two-walkers")
    expected = [r.obstacles for r in map(det.process, sequences[0].frames()) if r is not None]
    assert [list(r.reported) for r in run.records] == expected
    assert run.backend == det.backend


def test_numbers_in_range(evaluation):
    for run in evaluation.runs:
        m = run.metrics
        for key in ("recall", "precision", "false_alarm_rate", "top1_hit_rate", "steering_agreement",
                    "centre_error_fraction"):
            assert m[key] is None or 0.0 <= m[key] <= 1.0, (run.sequence, key)
        assert m["fps"] > 0 and m["frames"] == len(run.records)
        assert m["spurious_changes_per_s"] <= m["changes_per_s"]
    walkers = evaluation.run("paper", "two-walkers").metrics
    assert walkers["recall"] > 0.5 and walkers["tracks"] == 2  # the paper's own scene: a panning camera
    empty = evaluation.run("paper", "no-walkers").metrics
    assert empty["recall"] is None and empty["false_alarm_rate"] is not None and empty["tracks"] == 0


def test_overall_means_pools_and_groups(evaluation):
    overall = evaluation.overall["paper"]
    assert overall["mean"]["sequences"] == 3 and overall["pooled"]["sequences"] == 3
    recalls = [r.metrics["recall"] for r in evaluation.runs if r.metrics["recall"] is not None]
    assert overall["mean"]["recall"] == pytest.approx(sum(recalls) / len(recalls))
    assert overall["pooled"]["frames"] == sum(len(r.records) for r in evaluation.runs)
    assert set(overall["by_kind"]) == {"generated"}
    assert set(overall["by_camera"]) == {"pan", "static"}
    assert overall["by_camera"]["static"]["mean"]["sequences"] == 1


def test_json_round_trip(evaluation, tmp_path):
    path = evaluation.write_json(tmp_path / "evaluation.json")
    data = json.loads(path.read_text())
    assert Evaluation.from_dict(data).to_dict() == data
    assert not any(p.name.endswith(".part") for p in tmp_path.iterdir())
    assert data["settings"] == {"path_width": 0.3, "margin": 0.0, "min_iou": 0.3, "losses": False}
    assert len(data["runs"][0]["records"]) == 9
    assert all(not (isinstance(v, float) and math.isnan(v)) for v in data["runs"][2]["metrics"].values())


def test_two_configurations_including_the_dis_baseline(sequences):
    evaluation = evaluate({"ref": {"backend": "numpy"}, "dis": CONFIGURATIONS["dis-paper"]},
                          sequences[:1], progress=False)
    assert [r.backend for r in evaluation.runs] == ["numpy", "opencv-dis"]
    assert list(evaluation.overall) == ["ref", "dis"]


def test_configurations_resolve_and_take_a_backend():
    configs = resolve_configurations(["paper", "dis-paper"])
    assert list(configs) == ["paper", "dis-paper"]
    moved = with_backend(configs, "numpy")
    assert moved["paper"].detector["backend"] == "numpy"
    assert moved["dis-paper"].detector["backend"] == "opencv-dis"  # a configuration's own backend stays
    assert resolve_configurations({"x": {"block_size": 16}})["x"] == Configuration("x", {"block_size": 16}, "")
    with pytest.raises(ValueError, match="configuration must be one of"):
        resolve_configurations(["nope"])
    with pytest.raises(TypeError, match=r"configurations\['x'\] must be a mapping"):
        resolve_configurations({"x": 3})


def test_a_configuration_with_preset_settings_changed():
    from bbme import PRESETS
    from bbme.evaluation.configs import parse_configuration

    assert parse_configuration("default") is CONFIGURATIONS["default"]
    tuned = parse_configuration("default:spreads=2, max_vertical=none ,min_region_blocks=4,tracking=false")
    preset = tuned.detector["preset"]
    assert tuned.name == preset.name == "default:spreads=2, max_vertical=none ,min_region_blocks=4,tracking=false"
    assert (preset.spreads, preset.max_vertical, preset.min_region_blocks, preset.tracking) == (2.0, None, 4, False)
    assert isinstance(preset.spreads, float)
    assert preset.min_residual == PRESETS["default"].min_residual  # the rest is the base preset's
    dis = parse_configuration("dis-default:hold=1").detector
    assert dis["backend"] == "opencv-dis" and dis["preset"].hold == 1
    assert parse_configuration("paper:hold=3").detector["preset"].hold == 3
    assert list(resolve_configurations(["default", "default:hold=1"])) == ["default", "default:hold=1"]
    # The settings themselves are read by bbme.presets.with_settings (tests/test_stages.py); here, that a
    # configuration's errors name the configuration and keep their kind.
    with pytest.raises(ValueError, match="configuration must be one of"):
        parse_configuration("nope:hold=1")
    with pytest.raises(ValueError, match=r"configuration 'default:spread=2': 'spread' is not a preset setting"):
        parse_configuration("default:spread=2")
    with pytest.raises(TypeError, match=r"configuration 'default:hold=2.5': hold must be an integer"):
        parse_configuration("default:hold=2.5")


def test_bad_input_fails_before_any_work(sequences):
    never = Sequence("never", frames=lambda: pytest.fail("frames read"), frame_count=5, fps=10.0, truth={})
    with pytest.raises(ValueError, match="configuration 'bad': block_size"):
        evaluate({"bad": {"block_size": 0}}, [never], progress=False)
    with pytest.raises(ValueError, match="path_width must be in"):
        evaluate(["paper"], [never], path_width=0, progress=False)
    with pytest.raises(ValueError, match="names must be unique"):
        evaluate(["paper"], [never, never], progress=False)
    with pytest.raises(TypeError, match=r"sequences\[0\] must be a Sequence"):
        evaluate(["paper"], ["clip.mp4"], progress=False)


def test_a_sequence_delivering_fewer_frames_than_announced_is_an_error(sequences):
    short = sequences[2]
    liar = Sequence("liar", frames=short.frames, frame_count=short.frame_count + 2, fps=24.0, truth={})
    with pytest.raises(InputError, match="announces 10 frames but delivered 8"):
        evaluate({"ref": {"backend": "numpy"}}, [liar], progress=False)


def test_a_frame_of_another_size_names_the_sequence_and_frame(sequences):
    frames = list(sequences[2].frames())
    frames[3] = frames[3][:64]
    odd = Sequence("odd", frames=lambda: iter(frames), frame_count=len(frames), fps=24.0, truth={})
    with pytest.raises(InputError, match=r"sequence 'odd', frame 3: frame must keep the stream's shape"):
        evaluate({"ref": {"backend": "numpy"}}, [odd], progress=False)


def test_first_frames(sequences):
    cut = first_frames(sequences[0], 4)
    assert cut.frame_count == 4 and len(list(cut.frames())) == 4 and max(cut.truth) == 3
    assert first_frames(sequences[0], 99) is sequences[0]
    with pytest.raises(ValueError, match="frames must be an int >= 2"):
        first_frames(sequences[0], 1)
