"""Detection quality as a number: sequences with ground truth, a scene generator, metrics, reports.

A :class:`~bbme.evaluation.sequence.Sequence` is frames plus the true boxes of
the moving objects in each frame. Sequences come from the scene generator
(:mod:`bbme.evaluation.scenes`) or from recordings with ground truth on disk
(:mod:`bbme.evaluation.groundtruth`); the harness runs detector
configurations over them and scores what they report.
"""

from .configs import CONFIGURATIONS, Configuration
from .recordings import load_sequence, write_mot
from .runner import Evaluation, evaluate

__all__ = ["evaluate", "Evaluation", "CONFIGURATIONS", "Configuration", "load_sequence", "write_mot"]
