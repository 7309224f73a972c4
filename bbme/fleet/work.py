"""The unit of work, and where a batch folder keeps what each unit and recording wrote.

A *unit* is a recording, or with ``split_every=N`` one segment of it: the
segment starting at frame ``s`` reads frames ``s`` to ``s + N`` (one frame
of overlap with the next segment, which starts at ``s + N``) and writes the
results of frames ``s + 1`` to ``s + N``, so every frame after the first has
exactly one result. The last segment reads to the end.

The batch folder::

    run.json                          the options every result in the folder was made with
    recordings/ID.jsonl               a recording's JSON lines (bbme.records.frame_record)
    recordings/ID.json                its summary row, published last: the mark of a complete recording
    units/ID@START.jsonl, .json       a unit's lines and summary (only while its recording is incomplete)
    frames.csv | frames.parquet       every frame of the run's recordings, one row each
    summary.csv, summary.json         one row per recording; the whole run (evaluation, workers, failures)

Everything is written under a hidden temporary name and renamed into place
when complete (:mod:`bbme.outputs`), so a file under its final name is whole.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from ..outputs import OutputError, discard, partial_path, publish
from ..params import check_int
from ..video import JsonLinesWriter
from .inputs import Recording

__all__ = ["Unit", "plan_units", "Layout", "write_json", "read_json", "LinesWriter"]


@dataclass(frozen=True)
class Unit:
    """One piece of work: frames ``start`` to ``stop`` (inclusive; ``None``: to the end) of a recording.

    ``index`` and ``count`` place it among its recording's units.
    """

    recording: Recording
    start: int = 0
    stop: int | None = None
    index: int = 0
    count: int = 1

    @property
    def id(self) -> str:
        return f"{self.recording.id}@{self.start}"

    @property
    def expected_results(self) -> int | None:
        """Results it will write, where the recording announces its length."""
        last = self.stop if self.stop is not None else self.recording.frame_count
        if last is None:
            return None
        if self.stop is None:
            last -= 1  # frame_count counts frames, stop is an index
        return max(last - self.start, 0)


def plan_units(recordings, *, split_every: int | None = None) -> list[Unit]:
    """The units of ``recordings``: one each, or segments of ``split_every`` results.

    A recording of unknown length, or no longer than ``split_every`` results,
    stays whole.
    """
    if split_every is not None:
        split_every = check_int("split_every", split_every, minimum=1)
    units = []
    for recording in recordings:
        count = recording.frame_count
        if split_every is None or count is None or count - 1 <= split_every:
            units.append(Unit(recording))
            continue
        starts = list(range(0, count - 1, split_every))
        for i, start in enumerate(starts):
            stop = None if i == len(starts) - 1 else start + split_every
            units.append(Unit(recording, start=start, stop=stop, index=i, count=len(starts)))
    return units


class Layout:
    """The paths of a batch folder (see the module docstring)."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        self.recordings = self.root / "recordings"
        self.units = self.root / "units"
        self.run_file = self.root / "run.json"
        self.lock_file = self.root / ".bbme-batch.lock"

    def make(self) -> None:
        for folder in (self.root, self.recordings, self.units):
            try:
                folder.mkdir(exist_ok=True)
            except OSError as exc:
                raise OutputError(f"cannot make the folder {folder}: {exc.strerror or exc}") from None

    def recording_lines(self, recording_id: str) -> Path:
        return self.recordings / f"{recording_id}.jsonl"

    def recording_summary(self, recording_id: str) -> Path:
        return self.recordings / f"{recording_id}.json"

    def unit_lines(self, unit: Unit) -> Path:
        return self.units / f"{unit.id}.jsonl"

    def unit_summary(self, unit: Unit) -> Path:
        return self.units / f"{unit.id}.json"

    def table(self, name: str) -> Path:
        return self.root / name


def write_json(path: str | os.PathLike, data) -> Path:
    """Write ``data`` as JSON to ``path`` whole: a temporary file beside it, then renamed."""
    partial = partial_path(path)
    try:
        partial.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    except (OSError, ValueError) as exc:
        discard(partial)
        raise OutputError(f"cannot write {path}: {getattr(exc, 'strerror', None) or exc}") from None
    return publish(partial, path)


def read_json(path: str | os.PathLike):
    """The JSON at ``path``, or ``None`` when there is no such file."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        raise OutputError(f"cannot read {path}: {getattr(exc, 'strerror', None) or exc}") from None


class LinesWriter(JsonLinesWriter):
    """A unit's JSON lines under a temporary name: :meth:`commit` publishes them (empty ones too: a unit
    with no result still says so), :meth:`abort` removes them (a unit that fails leaves nothing)."""
