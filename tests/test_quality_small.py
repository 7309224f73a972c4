"""The small synthetic evaluation: the default preset against the paper's rule on the small generated suite.

The suite is seeded, so the numbers are the same on every run; what is checked
is what docs/QUALITY.md claims of the stages, at a size the test suite affords
(six 320x240 sequences of 24 frames, every camera motion and walker path).
"""

from __future__ import annotations

import warnings

import pytest

from bbme.evaluation import evaluate
from bbme.evaluation.scenes import suite


@pytest.fixture(scope="module")
def small():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # 'auto' on a CPU says so
        return evaluate(["paper", "default"], suite("small"), progress=False)


def test_every_frame_is_scored(small):
    for run in small.runs:
        sequence = small.sequences[run.sequence]
        assert [r.frame for r in run.records] == list(range(1, sequence["frame_count"]))


def test_the_default_preset_beats_the_paper_rule(small):
    paper, default = small.overall["paper"]["mean"], small.overall["default"]["mean"]
    assert default["recall"] > paper["recall"]
    assert default["precision"] > paper["precision"]
    assert default["false_alarm_rate"] < paper["false_alarm_rate"]
    assert default["spurious_changes_per_s"] < paper["spurious_changes_per_s"]
