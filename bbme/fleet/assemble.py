"""A recording's outputs from its units: its JSON lines, its metrics, and its summary row, published last.

Once every unit of a recording is complete, its units' JSON lines are
joined in frame order into ``recordings/ID.jsonl``, its evaluation records
(where it has ground truth) are scored as one run, and its summary row
``recordings/ID.json`` is published; only then are the unit files removed.
A run stopped anywhere in between leaves either the units (joined again by
the next run) or the complete recording.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

from ..evaluation.metrics import Counts, count, rates
from ..evaluation.runner import record_from_dict
from ..outputs import OutputError, discard, partial_path, publish
from .inputs import Recording
from .work import Layout, Unit, read_json, write_json

__all__ = ["complete_units", "assemble_recording", "remove_partials", "counts_from_dict"]


def complete_units(layout: Layout, units: list[Unit]) -> dict[str, dict]:
    """The summaries of those ``units`` that are complete on disk, by unit id."""
    found = {}
    for unit in units:
        summary = read_json(layout.unit_summary(unit))
        if summary is not None and layout.unit_lines(unit).is_file():
            found[unit.id] = summary
    return found


def counts_from_dict(data: dict) -> Counts:
    return Counts(**data)


def _check_joins(recording: Recording, summaries: list[dict]) -> None:
    """Every unit after the first starts where the one before it ended (its overlap frame)."""
    for before, after in zip(summaries, summaries[1:]):
        if after["results"] and before["last"] != after["start"]:
            raise OutputError(f"{recording.path}: the unit from frame {after['start']} does not join the one "
                              f"before it, which ended at frame {before['last']}")


def _join_lines(layout: Layout, recording: Recording, units: list[Unit]) -> Path:
    final = layout.recording_lines(recording.id)
    partial = partial_path(final)
    try:
        with open(partial, "wb") as out:
            for unit in units:
                with open(layout.unit_lines(unit), "rb") as part:
                    shutil.copyfileobj(part, out)
    except OSError as exc:
        discard(partial)
        raise OutputError(f"cannot write {final}: {exc.strerror or exc}") from None
    return publish(partial, final)


def _evaluation(summaries: list[dict]) -> dict | None:
    if any(s["evaluation"] is None for s in summaries):
        return None
    records = [record_from_dict(r) for s in summaries for r in s["evaluation"]["records"]]
    width = next((s["width"] for s in summaries if s["width"]), 1)
    counts = count(records, fps=summaries[0]["evaluation"]["fps"], frame_width=width)
    return {"metrics": rates(counts), "counts": dataclasses.asdict(counts)}


def assemble_recording(layout: Layout, recording: Recording, units: list[Unit], summaries: dict[str, dict]) -> dict:
    """Join a recording's complete units into its outputs; return its summary row.

    ``summaries`` holds every unit's summary (by unit id); those done in this
    run carry their ``attempts`` and the reasons of the attempts that failed.
    """
    ordered = sorted(units, key=lambda u: u.start)
    rows = [summaries[u.id] for u in ordered]
    _check_joins(recording, rows)
    _join_lines(layout, recording, ordered)
    results = sum(r["results"] for r in rows)
    detector_s = sum(r["detector_s"] for r in rows)
    errors = sorted({r["evaluation_error"] for r in rows if r.get("evaluation_error")})
    row = {
        "recording": recording.id, "path": recording.path, "kind": recording.kind, "status": "done",
        "results": results, "first": rows[0]["first"],
        "last": max((r["last"] for r in rows if r["last"] is not None), default=None),
        "units": len(rows), "seconds": round(sum(r["seconds"] for r in rows), 6),
        "detector_s": round(detector_s, 6), "fps": round(results / detector_s, 3) if detector_s > 0 else None,
        "workers": sorted({r["worker"] for r in rows}), "devices": sorted({r["device"] for r in rows}),
        "variant": rows[0]["variant"],
        "attempts": max(r.get("attempts", 1) for r in rows),
        "retried_after": [reason for r in rows for reason in r.get("retried_after", [])],
        "evaluation": _evaluation(rows), "evaluation_error": "; ".join(errors) or None,
        "unit_rows": [{k: r[k] for k in ("unit", "start", "results", "seconds", "detector_s", "worker", "device")}
                      for r in rows],
    }
    write_json(layout.recording_summary(recording.id), row)
    for unit in ordered:  # the recording is complete: its units are no longer needed
        for path in (layout.unit_lines(unit), layout.unit_summary(unit)):
            discard(path)
    return row


def remove_partials(layout: Layout) -> int:
    """Remove the hidden partial files that failed or killed units and writers left; how many."""
    removed = 0
    for folder in (layout.units, layout.recordings, layout.root):
        if not folder.is_dir():
            continue
        for path in folder.iterdir():
            if path.name.startswith(".") and ".partial" in path.name and path.is_file():
                discard(path)
                removed += 1
    return removed
