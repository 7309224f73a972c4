"""What ``bbme batch`` prints at the end: per-worker throughput, the evaluation, the failures."""

from __future__ import annotations

from tabulate import tabulate

from ..evaluation.report import COLUMNS, metric_cells

__all__ = ["worker_table", "evaluation_table", "recording_table", "failure_lines"]


def worker_table(report, *, tablefmt: str = "simple") -> str:
    """One row per worker: its device, units, results, busy time and frames per second."""
    rows = [[w["worker"], w["units"], w["results"], f"{w['busy_s']:.1f}", w["fps"], w["detector_fps"]]
            for w in report.workers]
    total = sum(w["results"] for w in report.workers)
    if len(rows) > 1 and report.elapsed_s > 0:
        rows.append(["all", sum(w["units"] for w in report.workers), total, f"{report.elapsed_s:.1f}",
                     round(total / report.elapsed_s, 2), ""])
    return tabulate(rows, headers=["worker", "units", "frames", "busy s", "fps (all work)", "fps (detector)"],
                    tablefmt=tablefmt, disable_numparse=True)


def evaluation_table(report, *, tablefmt: str = "simple") -> str:
    """Per recording with ground truth and overall (mean over recordings, pooled over frames)."""
    rows = [[r["recording"], *metric_cells(r["evaluation"]["metrics"])] for r in report.rows
            if r["status"] == "done" and r.get("evaluation")]
    if report.evaluation is not None:
        rows.append(["mean", *metric_cells(report.evaluation["mean"])])
        rows.append(["pooled", *metric_cells(report.evaluation["pooled"])])
    return tabulate(rows, headers=["recording", *(header for header, _, _ in COLUMNS)], tablefmt=tablefmt,
                    disable_numparse=True)


def recording_table(report, *, tablefmt: str = "simple") -> str:
    """One row per recording: status, frames, detector fps, devices, attempts."""
    rows = [[r["recording"], r["status"], r.get("results", ""), r.get("fps", ""), " ".join(r.get("devices", [])),
             r.get("attempts", "")] for r in report.rows]
    return tabulate(rows, headers=["recording", "status", "frames", "fps", "devices", "attempts"],
                    tablefmt=tablefmt, disable_numparse=True)


def failure_lines(report) -> list[str]:
    return [f"failed: {f['path']}: {f['reason']}" for f in report.failed]
