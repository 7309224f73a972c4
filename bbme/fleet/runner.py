"""One unit of work on one worker: read its frames, detect, write its JSON lines and summary.

:func:`process_unit` is what every engine's worker runs. Its JSON lines go
to ``units/ID@START.jsonl`` and its summary to ``units/ID@START.json``,
published in that order, so a unit whose summary exists is complete; a unit
that fails or whose worker dies leaves only a hidden partial file, which
the run removes at its end. Where ground truth sits beside the recording,
each frame's evaluation record (:class:`bbme.evaluation.metrics.FrameRecord`)
goes into the summary, for the recording's metrics once all its units are in.
"""

from __future__ import annotations

import itertools
import time
from typing import Callable

from ..backends import BackendUnavailableError
from ..backends.fallback import DeviceFaultError
from ..detector import Detector
from ..evaluation.configs import decide
from ..evaluation.groundtruth import GroundTruthError
from ..evaluation.recordings import load_sequence
from ..evaluation.runner import record_to_dict, true_decision
from ..evaluation.metrics import FrameRecord
from ..outputs import OutputError
from ..records import frame_record
from ..sources import ImageFolderSource, InputError, open_source
from .work import Layout, LinesWriter, Unit, write_json

__all__ = ["process_unit", "UnitFailure", "classify", "PROGRESS_EVERY_S"]

#: How often a unit reports the frames it has done (seconds).
PROGRESS_EVERY_S = 0.05


class UnitFailure(RuntimeError):
    """A unit could not be done; ``retry`` says whether another worker may succeed."""

    def __init__(self, message: str, *, retry: bool):
        super().__init__(message)
        self.retry = retry


def classify(exc: BaseException) -> UnitFailure:
    """The failure an exception from :func:`process_unit` means.

    A device that faults, or that cannot run here, may work on another
    worker; a recording that cannot be read, a frame that cannot be
    processed, an output that cannot be written, or anything else (a bug
    is not mended by running it again) fails for good.
    """
    if isinstance(exc, UnitFailure):
        return exc
    if isinstance(exc, (DeviceFaultError, BackendUnavailableError)):
        return UnitFailure(str(exc), retry=True)
    if isinstance(exc, (InputError, OutputError)):
        return UnitFailure(str(exc), retry=False)
    return UnitFailure(f"{type(exc).__name__}: {exc}", retry=False)


def _frames(unit: Unit, source):
    """The unit's frames with their stamps: frames ``start`` to ``stop`` of the source."""
    stop = None if unit.stop is None else unit.stop + 1
    if isinstance(source, ImageFolderSource) and unit.start:
        # Files are listed up front: skip the earlier ones without decoding them.
        source.files = source.files[unit.start:stop]
        return source.frames_with_time()
    # Video frames before the segment are decoded (OpenCV's seek is not frame-exact in every container).
    return itertools.islice(source.frames_with_time(), unit.start, stop)


def _truth(unit: Unit):
    """(sequence with ground truth or None, why there is none where there should be)."""
    if not unit.recording.truth:
        return None, None
    try:
        return load_sequence(unit.recording.path), None
    except (GroundTruthError, InputError) as exc:
        return None, str(exc)


def _warm_up(detector: Detector, frame) -> None:
    """Compile or load the kernels on ``frame``, outside every frame's time, and start afresh."""
    detector.process(frame)
    detector.process(frame)
    detector.reset()


def process_unit(unit: Unit, *, options: dict, backend: str, out_dir, worker: str = "",
                 on_frames: Callable[[int], None] | None = None) -> dict:
    """Run the detector over one unit and write its outputs.

    Parameters
    ----------
    unit : Unit
    options : dict
        Keyword arguments of :class:`bbme.Detector` other than ``backend``,
        ``fps`` and ``maps``.
    backend : str
        The device this worker runs on (``warp:cuda:1``, ``opencl:0:0``...).
    out_dir : path
        The batch folder (:class:`~bbme.fleet.work.Layout`).
    worker : str
        How the summary names the worker.
    on_frames : callable or None
        Called with the number of new results every :data:`PROGRESS_EVERY_S`
        seconds and at the end.

    Returns
    -------
    dict
        The unit's summary, as written to ``units/ID@START.json``.

    Raises
    ------
    Exception
        Whatever failed; :func:`classify` tells whether to retry it elsewhere.
    """
    started = time.perf_counter()
    layout = Layout(out_dir)
    recording = unit.recording
    sequence, truth_error = _truth(unit)
    source = open_source(recording.frames, topic=recording.topic)
    try:
        fps = sequence.fps if sequence is not None else source.fps  # as `bbme evaluate` times it
        detector = Detector(backend=backend, maps=False, fps=fps, **options)
        writer = LinesWriter(layout.unit_lines(unit))
    except BaseException:
        source.close()
        raise
    records, detector_s, reported, width = [], 0.0, 0, 0
    path_width, margin = detector.path_width, detector.margin
    last_report = time.perf_counter()
    first = last = None
    read = 0
    try:
        for read, (frame, stamp_ns) in enumerate(_frames(unit, source), start=1):
            if read == 1:
                width = int(frame.shape[1])
                _warm_up(detector, frame)
            tick = time.perf_counter()
            try:
                result = detector.process(frame)
            except ValueError as exc:  # a frame too small for one block, or of another size
                raise InputError(f"{recording.path}: frame {unit.start + read - 1}: {exc}") from None
            seconds = time.perf_counter() - tick
            if result is None:
                continue
            index = unit.start + result.frame_index
            record = frame_record(result, stamp_ns=stamp_ns, seconds=seconds)
            record["frame"] = index
            writer.write(record)
            detector_s += seconds
            first = index if first is None else first
            last = index
            if sequence is not None:
                truth = tuple(sequence.boxes(index))
                records.append(record_to_dict(FrameRecord(
                    frame=index, truth=truth, reported=tuple(result.obstacles),
                    decision=decide(result, path_width=path_width, margin=margin),
                    true_decision=true_decision(truth, width, path_width=path_width, margin=margin),
                    time_s=seconds)))
            if on_frames is not None and time.perf_counter() - last_report >= PROGRESS_EVERY_S:
                on_frames(writer.lines_written - reported)
                reported, last_report = writer.lines_written, time.perf_counter()
        if unit.start == 0 and read < 2:
            raise InputError(f"{recording.path} delivered {read} frame(s); detection compares consecutive "
                             f"frames and needs at least 2")
        writer.commit()
    except BaseException:
        writer.abort()
        raise
    finally:
        source.close()
        detector.reset()
    if on_frames is not None and writer.lines_written > reported:
        on_frames(writer.lines_written - reported)
    summary = {
        "unit": unit.id, "recording": recording.id, "start": unit.start, "stop": unit.stop,
        "index": unit.index, "count": unit.count, "results": writer.lines_written, "frames_read": read,
        "first": first, "last": last, "seconds": round(time.perf_counter() - started, 6),
        "detector_s": round(detector_s, 6), "worker": worker, "device": detector.backend,
        "variant": detector.variant, "fps": fps, "width": width,
        "evaluation": None if sequence is None else {"fps": sequence.fps, "records": records},
        "evaluation_error": truth_error,
    }
    write_json(layout.unit_summary(unit), summary)
    return summary
