"""Run detector configurations over sequences with ground truth and score them.

:func:`evaluate` is the harness behind ``bbme evaluate``: for every
configuration and sequence a fresh detector processes every frame in order,
each ``process`` call timed (the kernels warmed up on the first frame
beforehand, as ``bbme detect`` does), and the reported boxes, the steering
decision and the truth of each frame are recorded; then the metrics of
:mod:`bbme.evaluation.metrics` are computed per run and overall.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from tqdm import tqdm

from .. import __version__
from ..detector import Detector
from ..result import Obstacle
from ..steering import steer
from ..video import InputError
from .configs import Configuration, decide, resolve_configurations
from .losses import fates
from .metrics import MIN_IOU, Counts, FrameRecord, count, match_frame, mean_of, rates
from .sequence import Sequence, TruthBox

__all__ = ["Run", "Evaluation", "evaluate", "first_frames", "true_decision", "record_to_dict", "record_from_dict"]


@dataclass
class Run:
    """One configuration over one sequence: its records, counts and metrics."""

    configuration: str
    sequence: str
    backend: str
    variant: str
    frame_width: int
    records: list[FrameRecord]
    counts: Counts
    metrics: dict


def _summary(runs: list[Run]) -> dict:
    pooled = Counts()
    for run in runs:
        pooled = pooled + run.counts
    return {"mean": mean_of([run.metrics for run in runs]), "pooled": {**rates(pooled), "sequences": len(runs)}}


@dataclass
class Evaluation:
    """The results of :func:`evaluate`.

    Attributes
    ----------
    configurations : dict of name -> dict
        Each configuration's detector keyword arguments and description.
    sequences : dict of name -> dict
        Each sequence's kind, camera, fps, frame count, size and info.
    runs : list of Run
        Configuration-major, sequences in the order given.
    settings : dict
        ``path_width``, ``margin`` and ``min_iou`` of the scoring.
    """

    configurations: dict
    sequences: dict
    runs: list[Run]
    settings: dict
    version: str = __version__

    def run(self, configuration: str, sequence: str) -> Run:
        for run in self.runs:
            if run.configuration == configuration and run.sequence == sequence:
                return run
        raise KeyError(f"no run of configuration {configuration!r} on sequence {sequence!r}")

    @property
    def overall(self) -> dict:
        """Per configuration: ``mean`` over sequences (each counting once) and ``pooled`` over all frames,
        overall, ``by_kind`` (generated / real) and ``by_camera``."""
        out = {}
        for name in self.configurations:
            runs = [r for r in self.runs if r.configuration == name]
            entry = _summary(runs)
            for group, key in (("by_kind", "kind"), ("by_camera", "camera")):
                values = sorted({self.sequences[r.sequence][key] for r in runs})
                entry[group] = {v: _summary([r for r in runs if self.sequences[r.sequence][key] == v])
                                for v in values}
            out[name] = entry
        return out

    def to_dict(self) -> dict:
        """JSON-ready: plain dicts, lists, strings, numbers and None."""
        return {
            "version": self.version,
            "settings": dict(self.settings),
            "configurations": self.configurations,
            "sequences": self.sequences,
            "overall": self.overall,
            "runs": [{
                "configuration": r.configuration, "sequence": r.sequence, "backend": r.backend,
                "variant": r.variant, "frame_width": r.frame_width, "metrics": r.metrics,
                "counts": _counts_to_dict(r.counts),
                "records": [record_to_dict(x) for x in r.records],
            } for r in self.runs],
        }

    @classmethod
    def from_dict(cls, data: Mapping) -> "Evaluation":
        """The inverse of :meth:`to_dict`."""
        runs = [Run(configuration=r["configuration"], sequence=r["sequence"], backend=r["backend"],
                    variant=r["variant"], frame_width=r["frame_width"],
                    records=[record_from_dict(x) for x in r["records"]],
                    counts=Counts(**r["counts"]), metrics=r["metrics"]) for r in data["runs"]]
        return cls(configurations=data["configurations"], sequences=data["sequences"], runs=runs,
                   settings=data["settings"], version=data.get("version", __version__))

    def write_json(self, path) -> Path:
        """Write :meth:`to_dict` to ``path`` whole (under a temporary name first, then renamed)."""
        path = Path(path)
        partial = path.with_name(f".{path.name}.part")
        partial.write_text(json.dumps(self.to_dict(), indent=1) + "\n", encoding="utf-8")
        partial.replace(path)
        return path


def _counts_to_dict(c: Counts) -> dict:
    return {k: (list(v) if isinstance(v, list) else dict(v) if isinstance(v, dict) else v)
            for k, v in vars(c).items()}


def record_to_dict(r: FrameRecord) -> dict:
    """``r`` as plain JSON values (the layout of an evaluation's ``records``; :func:`record_from_dict` reads it)."""
    return {
        "frame": r.frame,
        "truth": [[b.track_id, b.x0, b.y0, b.x1, b.y1, b.label] for b in r.truth],
        "reported": [[b.x0, b.y0, b.x1, b.y1] for b in r.reported],
        "decision": r.decision, "true_decision": r.true_decision, "time_s": r.time_s,
        **({"fates": list(r.fates)} if r.fates else {}),
    }


def record_from_dict(d: Mapping) -> FrameRecord:
    """The :class:`FrameRecord` that :func:`record_to_dict` wrote."""
    return FrameRecord(frame=d["frame"], truth=tuple(TruthBox(*b) for b in d["truth"]),
                       reported=tuple(Obstacle(*b) for b in d["reported"]), decision=d["decision"],
                       true_decision=d["true_decision"], time_s=d["time_s"], fates=tuple(d.get("fates", ())))


def true_decision(truth, frame_width: int, *, path_width: float, margin: float) -> str:
    """The steering decision from the true boxes, as :func:`bbme.steer` makes it from obstacles."""
    obstacles = [Obstacle(b.x0, b.y0, b.x1, b.y1) for b in truth]
    return steer(obstacles, frame_width, path_width=path_width, margin=margin).decision.value


def first_frames(sequence: Sequence, frames: int) -> Sequence:
    """``sequence`` cut to its first ``frames`` frames (all of them if it is shorter)."""
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 2:
        raise ValueError(f"frames must be an int >= 2 (detection compares consecutive frames), got {frames!r}")
    if frames >= sequence.frame_count:
        return sequence

    def limited():
        source = sequence.frames()
        try:
            for index, frame in enumerate(source):
                if index >= frames:
                    break
                yield frame
        finally:
            getattr(source, "close", lambda: None)()

    return Sequence(name=sequence.name, frames=limited, frame_count=frames, fps=sequence.fps,
                    truth={i: b for i, b in sequence.truth.items() if i < frames}, kind=sequence.kind,
                    camera=sequence.camera, info={**sequence.info, "first_frames": frames})


def _detector(config: Configuration, *, fps: float | None, path_width: float, margin: float,
              losses: bool = False) -> Detector:
    # Only the boxes are scored; the detector steers with the harness's own settings, and knows the frame rate.
    # The fates of missed boxes need the block maps.
    options = {"maps": False, "fps": fps, "path_width": path_width, "margin": margin, **config.detector,
               **({"maps": True} if losses else {})}
    try:
        return Detector(**options)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"configuration {config.name!r}: {exc}") from None


def _process(detector: Detector, frame, sequence: Sequence, index: int):
    try:
        return detector.process(frame)
    except (TypeError, ValueError) as exc:  # a frame of another size, or too small for one block
        raise InputError(f"sequence {sequence.name!r}, frame {index}: {exc}") from None


def _fates(result, truth, detector: Detector, min_iou: float) -> tuple[str, ...]:
    matched = {i for i, _, _ in match_frame(truth, result.obstacles, min_iou=min_iou)}
    g = detector.geometry
    return fates(truth, matched, detections=result.detections, obstacles=result.obstacles, mask=result.mask,
                 valid=result.valid, cell=g.block_size * g.scale, min_iou=min_iou)


def _run_one(config: Configuration, sequence: Sequence, *, path_width: float, margin: float, min_iou: float,
             losses: bool, bar) -> Run:
    detector = _detector(config, fps=sequence.fps, path_width=path_width, margin=margin, losses=losses)
    records: list[FrameRecord] = []
    delivered = 0
    width = 0
    frames = sequence.frames()
    try:
        for index, frame in enumerate(frames):
            delivered += 1
            bar.update(1)
            if index == 0:
                width = int(frame.shape[1])
                # Kernels compile or load on their first launch; keep that out of every frame's time.
                _process(detector, frame, sequence, index)
                _process(detector, frame, sequence, index)
                detector.reset()
                _process(detector, frame, sequence, index)
                continue
            tick = time.perf_counter()
            result = _process(detector, frame, sequence, index)
            seconds = time.perf_counter() - tick
            truth = tuple(sequence.boxes(index))
            records.append(FrameRecord(
                frame=index, truth=truth, reported=tuple(result.obstacles),
                decision=decide(result, path_width=path_width, margin=margin),
                true_decision=true_decision(truth, width, path_width=path_width, margin=margin),
                time_s=seconds, fates=_fates(result, truth, detector, min_iou) if losses else (),
            ))
    finally:
        getattr(frames, "close", lambda: None)()
        backend, variant = detector.backend, detector.variant
        detector.reset()
    if delivered != sequence.frame_count:
        raise InputError(f"sequence {sequence.name!r} announces {sequence.frame_count} frames "
                         f"but delivered {delivered}")
    counts = count(records, fps=sequence.fps, frame_width=width, min_iou=min_iou)
    return Run(configuration=config.name, sequence=sequence.name, backend=backend, variant=variant,
               frame_width=width, records=records, counts=counts, metrics=rates(counts))


def _check_sequences(sequences) -> list[Sequence]:
    if isinstance(sequences, Sequence):
        sequences = [sequences]
    if not hasattr(sequences, "__iter__"):
        raise TypeError(f"sequences must be a sequence of Sequence, got {type(sequences).__name__}")
    sequences = list(sequences)
    if not sequences:
        raise ValueError("sequences must hold at least one Sequence, got none")
    names = set()
    for i, s in enumerate(sequences):
        if not isinstance(s, Sequence):
            raise TypeError(f"sequences[{i}] must be a Sequence, got {type(s).__name__} {s!r}")
        if s.frame_count < 2:
            raise ValueError(f"sequence {s.name!r} must have at least 2 frames, got {s.frame_count}")
        if s.name in names:
            raise ValueError(f"sequence names must be unique, got {s.name!r} twice")
        names.add(s.name)
    return sequences


def evaluate(configurations, sequences, *, path_width: float = 0.3, margin: float = 0.0, progress: bool = True,
             min_iou: float = MIN_IOU, losses: bool = False) -> Evaluation:
    """Run every configuration over every sequence and score the results.

    Parameters
    ----------
    configurations : str, sequence or mapping
        Names of :data:`~bbme.evaluation.configs.CONFIGURATIONS`, or a
        mapping ``name -> bbme.Detector keyword arguments`` (see
        :func:`~bbme.evaluation.configs.resolve_configurations`).
    sequences : Sequence or sequence of Sequence
        Uniquely named, each of at least 2 frames.
    path_width, margin : float, keyword-only
        Steering settings (:func:`bbme.steer`) for both the detected and the
        true decisions.
    progress : bool, keyword-only
        Show one progress bar over all frames (tqdm, on stderr).
    min_iou : float, keyword-only
        Horizontal IoU for a match (default 0.3).
    losses : bool, keyword-only
        Also record where each true box went (:mod:`bbme.evaluation.losses`;
        the metrics' ``fates``). The detectors then return their block maps
        (``maps=True``), whose transfer the fps includes.

    Returns
    -------
    Evaluation

    Raises
    ------
    TypeError, ValueError
        Bad arguments or configurations, before any frame is processed.
    bbme.video.InputError
        A sequence whose frames cannot be processed (a frame of another
        size) or that delivers another number of frames than it announces.
    """
    configs = resolve_configurations(configurations)
    sequences = _check_sequences(sequences)
    steer([], 1, path_width=path_width, margin=margin)  # validates both before any work
    if isinstance(min_iou, bool) or not isinstance(min_iou, (int, float)) or not 0 < min_iou <= 1:
        raise ValueError(f"min_iou must be in (0, 1], got {min_iou!r}")
    if not isinstance(losses, bool):
        raise TypeError(f"losses must be a bool, got {type(losses).__name__} {losses!r}")
    for config in configs.values():
        # A configuration that cannot be made fails before any run.
        _detector(config, fps=None, path_width=path_width, margin=margin).reset()
    total = len(configs) * sum(s.frame_count for s in sequences)
    runs = []
    with tqdm(total=total, unit="frame", disable=not progress, leave=False, dynamic_ncols=True) as bar:
        for config in configs.values():
            for sequence in sequences:
                bar.set_description(f"{config.name} on {sequence.name}", refresh=False)
                runs.append(_run_one(config, sequence, path_width=path_width, margin=margin, min_iou=min_iou,
                                     losses=losses, bar=bar))
    return Evaluation(
        configurations={name: _json_ready(c.as_dict()) for name, c in configs.items()},
        sequences={s.name: {"kind": s.kind, "camera": s.camera, "fps": s.fps, "frame_count": s.frame_count,
                            "info": _json_ready(s.info)} for s in sequences},
        runs=runs,
        settings={"path_width": float(path_width), "margin": float(margin), "min_iou": float(min_iou),
                  "losses": losses},
    )


def _json_ready(value):
    """``value`` with anything JSON cannot hold turned into its string."""
    if isinstance(value, Mapping):
        return {str(k): _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)
