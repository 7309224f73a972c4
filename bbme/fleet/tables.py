"""The run's tables: every frame of every recording, and one row per recording.

The per-frame table is CSV by default (the standard library's ``csv``), or
Parquet with ``table="parquet"``, which needs pyarrow (``pip install
'bbme[parquet]'``). Its columns, :data:`FRAME_COLUMNS`: the recording's id,
the frame's index and timestamp, the threshold, how many obstacles and the
box of the largest, the steering decision and offset, how many tracks and
the shortest time to contact among them, and the detector's time. Every
field of every frame is in the recordings' JSON lines; the table is for
filtering a fleet's frames at once (the near misses: small ``ttc_s``).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from ..outputs import OutputError, discard, partial_path, publish

__all__ = ["FRAME_COLUMNS", "SUMMARY_COLUMNS", "TABLE_FORMATS", "frame_row", "write_frames_table",
           "write_summary_csv", "check_table_format"]

FRAME_COLUMNS = ("recording", "frame", "stamp_s", "threshold", "obstacles", "x0", "y0", "x1", "y1", "decision",
                 "offset", "tracks", "ttc_s", "time_s")
SUMMARY_COLUMNS = ("recording", "status", "results", "fps", "seconds", "devices", "attempts", "recall",
                   "precision", "false_alarm_rate", "steering_agreement", "reason", "path")
TABLE_FORMATS = {"csv": "frames.csv", "parquet": "frames.parquet"}
PARQUET_HINT = "pip install 'bbme[parquet]' (pyarrow)"


def check_table_format(table: str) -> str:
    """Validate ``table``; ``"parquet"`` also needs pyarrow importable (OutputError says what to install)."""
    if table not in TABLE_FORMATS:
        raise ValueError(f"table must be one of {sorted(TABLE_FORMATS)}, got {table!r}")
    if table == "parquet":
        try:
            import pyarrow  # noqa: F401
            import pyarrow.parquet  # noqa: F401
        except ImportError:
            raise OutputError(f"a Parquet table needs pyarrow: {PARQUET_HINT}") from None
    return table


def frame_row(recording_id: str, record: dict) -> dict:
    """One row of the per-frame table from a JSON line (:func:`bbme.records.frame_record`)."""
    largest = record["obstacles"][0] if record["obstacles"] else {}
    times = [t["ttc_s"] for t in record.get("tracks", []) if t.get("ttc_s") is not None]
    return {
        "recording": recording_id, "frame": record["frame"], "stamp_s": record.get("stamp_s"),
        "threshold": record["threshold"], "obstacles": len(record["obstacles"]),
        **{k: largest.get(k) for k in ("x0", "y0", "x1", "y1")},
        "decision": record["decision"], "offset": record.get("offset"), "tracks": len(record.get("tracks", [])),
        "ttc_s": min(times) if times else None, "time_s": record.get("time_s"),
    }


def _rows(sources):
    """Rows of every ``(recording id, JSON lines path)``, one recording at a time."""
    for recording_id, path in sources:
        with open(path, encoding="utf-8") as lines:
            yield [frame_row(recording_id, json.loads(line)) for line in lines if line.strip()]


def _write_csv(partial: Path, sources) -> int:
    written = 0
    with open(partial, "w", newline="", encoding="utf-8") as out:
        writer = csv.DictWriter(out, fieldnames=FRAME_COLUMNS)
        writer.writeheader()
        for rows in _rows(sources):
            writer.writerows(rows)
            written += len(rows)
    return written


def _write_parquet(partial: Path, sources) -> int:
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([("recording", pa.string()), ("frame", pa.int64()), ("stamp_s", pa.float64()),
                        ("threshold", pa.int64()), ("obstacles", pa.int64()), ("x0", pa.int64()),
                        ("y0", pa.int64()), ("x1", pa.int64()), ("y1", pa.int64()), ("decision", pa.string()),
                        ("offset", pa.float64()), ("tracks", pa.int64()), ("ttc_s", pa.float64()),
                        ("time_s", pa.float64())])
    written = 0
    with pq.ParquetWriter(partial, schema) as writer:
        for rows in _rows(sources):
            if rows:
                writer.write_table(pa.Table.from_pylist(rows, schema=schema))
                written += len(rows)
    return written


def write_frames_table(path, sources, *, table: str = "csv") -> int:
    """Write the per-frame table of ``sources`` (``(recording id, JSON lines path)`` pairs) whole; rows written."""
    check_table_format(table)
    partial = partial_path(path)
    try:
        written = (_write_parquet if table == "parquet" else _write_csv)(partial, sources)
    except (OSError, ValueError) as exc:
        discard(partial)
        raise OutputError(f"cannot write {path}: {getattr(exc, 'strerror', None) or exc}") from None
    publish(partial, path)
    return written


def summary_row(row: dict) -> dict:
    """One row of ``summary.csv`` from a recording's summary (done or failed)."""
    metrics = (row.get("evaluation") or {}).get("metrics", {})
    return {
        "recording": row["recording"], "status": row["status"], "results": row.get("results"),
        "fps": row.get("fps"), "seconds": row.get("seconds"), "devices": " ".join(row.get("devices", [])),
        "attempts": row.get("attempts"), **{k: metrics.get(k) for k in
                                            ("recall", "precision", "false_alarm_rate", "steering_agreement")},
        "reason": row.get("reason") or row.get("evaluation_error"), "path": row["path"],
    }


def write_summary_csv(path, rows: list[dict]) -> Path:
    partial = partial_path(path)
    try:
        with open(partial, "w", newline="", encoding="utf-8") as out:
            writer = csv.DictWriter(out, fieldnames=SUMMARY_COLUMNS)
            writer.writeheader()
            writer.writerows(summary_row(r) for r in rows)
    except OSError as exc:
        discard(partial)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    return publish(partial, path)
