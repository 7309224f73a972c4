"""A batch run: every recording of a fleet through the detector, restartable, on every worker there is.

:func:`run_batch` is what ``bbme batch`` runs: it validates everything,
finds the recordings (:mod:`~bbme.fleet.inputs`), skips those complete in
the batch folder from an earlier run, cuts the rest into units
(:mod:`~bbme.fleet.work`), runs them on an engine (:mod:`~bbme.fleet.local`
or :mod:`~bbme.fleet.ray_engine`), joins each recording's units
(:mod:`~bbme.fleet.assemble`) and writes the run's tables
(:mod:`~bbme.fleet.tables`) and ``summary.json``.
"""

from __future__ import annotations

import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from tqdm import tqdm

from .. import __version__
from ..backends import get_backend
from ..detector import Detector
from ..evaluation.metrics import Counts, mean_of, rates
from ..outputs import OutputError, check_outputs
from ..params import check_int
from ..presets import DEFAULT_PRESET, Preset, resolve_preset
from .assemble import assemble_recording, complete_units, counts_from_dict, remove_partials
from ..devices import worker_devices
from .inputs import discover, recording_id
from .local import run_local
from .lock import folder_lock
from .schedule import Event, Outcome
from .tables import TABLE_FORMATS, check_table_format, write_frames_table, write_summary_csv
from .work import Layout, plan_units, read_json, write_json

__all__ = ["ENGINES", "BatchReport", "BatchError", "run_batch"]

ENGINES = ("local", "ray")


class BatchError(ValueError):
    """The batch folder holds results made with other options."""


@dataclass
class BatchReport:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out_dir : Path
    rows : list of dict
        One summary row per recording, in input order: ``status`` ``"done"``
        (with its numbers), ``"failed"`` (with its ``reason``), or
        ``"interrupted"`` (the run was stopped before it was complete).
    processed, skipped : list of str
        Ids of the recordings done in this run, and of those complete from an earlier one.
    failed : list of dict
        ``recording``, ``path``, ``reason`` of each recording not done.
    workers : list of dict
        Per worker: ``worker``, ``device``, ``units``, ``results``, ``busy_s``
        (wall time in units), ``fps`` (results per busy second: decoding,
        detection and writing) and ``detector_fps``.
    evaluation : dict or None
        ``pooled`` (over every frame) and ``mean`` (each recording once) of
        the recordings with ground truth, and ``recordings`` (their ids).
    notes : list of str
        Every one-line message of the run (skips, retries, fallbacks).
    """

    out_dir: Path
    rows: list[dict] = field(default_factory=list)
    processed: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)
    failed: list[dict] = field(default_factory=list)
    workers: list[dict] = field(default_factory=list)
    evaluation: dict | None = None
    notes: list[str] = field(default_factory=list)
    interrupted: bool = False
    elapsed_s: float = 0.0
    files: list[Path] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"version": __version__, "out_dir": str(self.out_dir), "elapsed_s": round(self.elapsed_s, 3),
                "interrupted": self.interrupted, "processed": self.processed, "skipped": self.skipped,
                "failed": self.failed, "workers": self.workers, "evaluation": self.evaluation,
                "notes": self.notes, "recordings": self.rows}


def _detector_options(preset, block_size, search_range, scale, min_column_blocks, variant, fallback, path_width,
                      margin) -> dict:
    options = {"preset": preset, "block_size": block_size, "search_range": search_range, "scale": scale,
               "min_column_blocks": min_column_blocks, "variant": variant, "fallback": fallback,
               "path_width": path_width, "margin": margin}
    Detector(backend="numpy", maps=False, **{**options, "variant": None})  # every option checked before any work
    return options


def _fingerprint(options: dict, *, backend: str, split_every: int | None) -> dict:
    """What the results in a batch folder depend on (not where they ran: exact backends agree bit for bit)."""
    preset = resolve_preset(options["preset"])
    exact = backend in ("auto", "warp", "opencl") or get_backend(backend).exact
    return {"preset": preset.as_dict() if isinstance(options["preset"], Preset) else preset.name,
            **{k: options[k] for k in ("block_size", "search_range", "scale", "min_column_blocks",
                                       "path_width", "margin")},
            "backend": "bit-exact" if exact else backend, "split_every": split_every}


def _check_run_file(layout: Layout, fingerprint: dict) -> None:
    earlier = read_json(layout.run_file)
    if earlier is None:
        write_json(layout.run_file, fingerprint)
        return
    changed = [f"{k}: {earlier.get(k)!r} there, {v!r} here" for k, v in fingerprint.items() if earlier.get(k) != v]
    if changed:
        raise BatchError(f"--out-dir {layout.root} holds results made with other options ({'; '.join(changed)}); "
                         f"choose another folder, or the same options")


class _Progress:
    """One bar over the run's frames, its text the recordings done; frames of a failed attempt taken back."""

    def __init__(self, *, total: int | None, recordings: int, enabled: bool, log):
        self.bar = tqdm(total=total, unit="frame", disable=not enabled, dynamic_ncols=True, leave=False,
                        desc=f"0/{recordings} recordings")
        self.recordings, self.done_recordings = recordings, 0
        self.counted: dict[str, int] = {}
        self.units_left: dict[str, int] = {}
        self.log = log

    def __call__(self, event: Event) -> None:
        if event.kind == "started":
            self.bar.update(-self.counted.pop(event.unit, 0))  # a retry counts its frames afresh
        elif event.kind == "frames":
            self.counted[event.unit] = self.counted.get(event.unit, 0) + event.frames
            self.bar.update(event.frames)
        elif event.kind == "done":
            recording = event.unit.rsplit("@", 1)[0]
            self.units_left[recording] -= 1
            if not self.units_left[recording]:
                self.done_recordings += 1
                self.bar.set_description(f"{self.done_recordings}/{self.recordings} recordings", refresh=False)
        elif event.kind in ("died", "failed"):
            self.log(f"{event.message}" + ("" if event.unit is None else f" ({event.unit})"))
        elif event.kind == "warning":
            self.log(f"warning: {event.worker}: {event.message.removeprefix('bbme: ')}")

    def close(self) -> None:
        self.bar.close()


def _workers(summaries: list[dict]) -> list[dict]:
    by_worker: dict[str, dict] = {}
    for s in summaries:
        w = by_worker.setdefault(s["worker"], {"worker": s["worker"], "device": s["device"], "units": 0,
                                               "results": 0, "busy_s": 0.0, "detector_s": 0.0})
        w["units"] += 1
        w["results"] += s["results"]
        w["busy_s"] += s["seconds"]
        w["detector_s"] += s["detector_s"]
    out = []
    for w in sorted(by_worker.values(), key=lambda w: w["worker"]):
        w["fps"] = round(w["results"] / w["busy_s"], 2) if w["busy_s"] > 0 else None
        w["detector_fps"] = round(w["results"] / w["detector_s"], 2) if w["detector_s"] > 0 else None
        w["busy_s"], w["detector_s"] = round(w["busy_s"], 3), round(w["detector_s"], 3)
        out.append(w)
    return out


def _overall(rows: list[dict]) -> dict | None:
    scored = [r for r in rows if r["status"] == "done" and r.get("evaluation")]
    if not scored:
        return None
    pooled = Counts()
    for r in scored:
        pooled = pooled + counts_from_dict(r["evaluation"]["counts"])
    return {"recordings": [r["recording"] for r in scored], "pooled": rates(pooled),
            "mean": mean_of([r["evaluation"]["metrics"] for r in scored])}


def run_batch(inputs, out_dir, *, engine: str = "local", backend: str = "auto", devices=None,
              workers: int | None = None, address: str | None = None, num_cpus: int | None = None,
              split_every: int | None = None, retries: int = 2, table: str = "csv", topic: str | None = None,
              preset=DEFAULT_PRESET, block_size: int = 8, search_range: int = 16, scale: int = 0,
              min_column_blocks: int = 3, variant: str | None = None, fallback: str | None = None,
              path_width: float = 0.3, margin: float = 0.0, progress: bool = False,
              log: Callable[[str], None] | None = None, on_event: Callable[[Event], None] | None = None
              ) -> BatchReport:
    """Run every recording of ``inputs`` through the detector, writing into ``out_dir``.

    Parameters
    ----------
    inputs : sequence of path
        Video files, image folders, bags, MOTChallenge folders, or text files
        listing them (:func:`bbme.fleet.inputs.discover`).
    out_dir : path
        The batch folder (created if absent; see :mod:`bbme.fleet.work`).
        Recordings complete there from an earlier run with the same options
        are skipped; other options are refused.
    engine : {"local", "ray"}, keyword-only
        Worker processes on this machine, or actors on a Ray cluster.
    backend, devices, workers : keyword-only
        Where the workers run (:func:`bbme.devices.worker_devices`; for
        Ray, :func:`bbme.fleet.ray_engine.run_ray`).
    address, num_cpus : keyword-only
        The Ray cluster (``"auto"``, ``HOST:PORT``, or ``None`` for a local one
        of ``num_cpus`` CPUs).
    split_every : int or None, keyword-only
        Cut recordings into units of this many results, with one frame of overlap.
    retries : int, keyword-only
        Further attempts of a unit whose worker died or whose device faulted (2).
    table : {"csv", "parquet"}, keyword-only
        Format of the per-frame table.
    topic : str or None, keyword-only
        Image topic of the bags.
    preset ... margin : keyword-only
        The options of :class:`bbme.Detector`.
    progress : bool, keyword-only
        One tqdm bar on stderr over the frames, its text the recordings done.
    log : callable or None, keyword-only
        Gets every one-line message as it happens (they are all in the
        report's ``notes`` too).
    on_event : callable or None, keyword-only
        Gets every :class:`~bbme.fleet.schedule.Event` of the workers.

    Returns
    -------
    BatchReport

    Raises
    ------
    TypeError, ValueError
        Bad options (:class:`BatchError`: the folder holds results made with
        other options), before any work.
    bbme.outputs.OutputError
        The folder is an input, holds one, is in use by another run, or
        cannot be written.
    bbme.fleet.ray_engine.RayUnavailableError
        ``engine="ray"`` without Ray, or with a cluster that cannot be reached.
    """
    started = time.perf_counter()
    if not isinstance(out_dir, (str, os.PathLike)):
        raise TypeError(f"out_dir must be a path, got {type(out_dir).__name__} {out_dir!r}")
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {list(ENGINES)}, got {engine!r}")
    retries = check_int("retries", retries, minimum=0)
    if split_every is not None:
        split_every = check_int("split_every", split_every, minimum=1)
    if workers is not None:
        workers = check_int("workers", workers, minimum=1)
    check_table_format(table)
    options = _detector_options(preset, block_size, search_range, scale, min_column_blocks, variant, fallback,
                                path_width, margin)
    report = BatchReport(out_dir=Path(out_dir))

    def say(message: str) -> None:
        report.notes.append(message)
        if log is not None:
            log(message)

    if engine == "ray" and devices is not None:
        raise ValueError("devices applies to the local engine; on a Ray cluster the actors get their GPUs from Ray "
                         f"(workers= sets how many), got devices={devices!r}")
    if engine == "ray":
        from .ray_engine import import_ray
        import_ray()
        worker_list = None
        if backend not in ("auto",):
            get_backend(backend).resolve_variant(variant)
    else:
        worker_list, note = worker_devices(backend, workers=workers, devices=devices)
        for device in sorted(set(worker_list)):
            get_backend(device).resolve_variant(variant)
        if note:
            warnings.warn(note, RuntimeWarning, stacklevel=2)
    recordings, problems, notes = discover(inputs, topic=topic)
    for note in notes:
        say(note)
    if Path(out_dir).exists() and not Path(out_dir).is_dir():
        raise OutputError(f"--out-dir {out_dir} is a file, not a folder")
    check_outputs({**{f"input {r.path}": r.path for r in recordings},
                   **{f"input {r.frames}": r.frames for r in recordings}}, {"--out-dir": out_dir})
    layout = Layout(out_dir)
    layout.make()
    with folder_lock(layout.lock_file):
        _check_run_file(layout, _fingerprint(options, backend=backend, split_every=split_every))
        _run(report, layout, recordings, problems, options=options, engine=engine, backend=backend,
             worker_list=worker_list, workers=workers, address=address, num_cpus=num_cpus,
             split_every=split_every, retries=retries, table=table, progress=progress, say=say,
             on_event=on_event)
        report.elapsed_s = time.perf_counter() - started
        report.files.append(write_json(layout.table("summary.json"), report.to_dict()))
    return report


def _run(report, layout, recordings, problems, *, options, engine, backend, worker_list, workers, address,
         num_cpus, split_every, retries, table, progress, say, on_event) -> None:
    done_rows = {}
    for recording in recordings:
        row = read_json(layout.recording_summary(recording.id))
        if row is not None and layout.recording_lines(recording.id).is_file():
            done_rows[recording.id] = row
    report.skipped = [r.id for r in recordings if r.id in done_rows]
    if report.skipped:
        shown = ", ".join(report.skipped[:10]) + (f" and {len(report.skipped) - 10} more"
                                                 if len(report.skipped) > 10 else "")
        say(f"skipped {len(report.skipped)} recording(s) complete from an earlier run: {shown}")
    todo = [r for r in recordings if r.id not in done_rows]
    units = plan_units(todo, split_every=split_every)
    earlier = complete_units(layout, units)
    pending = [u for u in units if u.id not in earlier]
    expected = [u.expected_results for u in pending]
    bar = _Progress(total=None if None in expected else sum(expected), recordings=len(todo),
                    enabled=progress, log=say)
    for unit in units:
        bar.units_left[unit.recording.id] = bar.units_left.get(unit.recording.id, 0) + (unit.id not in earlier)

    def events(event: Event) -> None:
        bar(event)
        if on_event is not None:
            on_event(event)

    try:
        if engine == "ray":
            from .ray_engine import run_ray
            outcome = run_ray(pending, options=options, out_dir=layout.root, backend=backend, workers=workers,
                              address=address, num_cpus=num_cpus, retries=retries, on_event=events)
        else:
            outcome = run_local(pending, devices=worker_list, options=options, out_dir=layout.root,
                                retries=retries, on_event=events)
    except KeyboardInterrupt:
        outcome = Outcome(interrupted=True)
    finally:
        bar.close()
    report.interrupted = outcome.interrupted
    summaries = {**earlier, **outcome.done}
    failures = {f.unit.id: f for f in outcome.failed.values()}
    rows = {}
    for recording in todo:
        mine = [u for u in units if u.recording.id == recording.id]
        if all(u.id in summaries for u in mine):
            rows[recording.id] = assemble_recording(layout, recording, mine, summaries)
            report.processed.append(recording.id)
            continue
        reasons = [f"from frame {u.start}: {failures[u.id].reason}" if len(mine) > 1 else failures[u.id].reason
                   for u in mine if u.id in failures]
        status = "failed" if reasons or not outcome.interrupted else "interrupted"
        reason = "; ".join(reasons) or ("interrupted before it was complete" if outcome.interrupted else "not run")
        rows[recording.id] = {"recording": recording.id, "path": recording.path, "kind": recording.kind,
                              "status": status, "reason": reason,
                              "attempts": max((outcome.attempts.get(u.id, 0) for u in mine), default=0)}
    rows.update(done_rows)
    remove_partials(layout)
    report.rows = [rows[r.id] for r in recordings]
    for spec, reason in problems.items():
        rid = recording_id(spec) if os.path.exists(spec) else spec
        report.rows.append({"recording": rid, "path": os.path.realpath(spec), "kind": "", "status": "failed",
                            "reason": reason, "attempts": 0})
    report.failed = [{"recording": r["recording"], "path": r["path"], "reason": r["reason"]}
                     for r in report.rows if r["status"] == "failed"]
    report.workers = _workers(list(outcome.done.values()))
    report.evaluation = _overall(report.rows)
    complete = [(r["recording"], layout.recording_lines(r["recording"])) for r in report.rows if r["status"] == "done"]
    frames_path = layout.table(TABLE_FORMATS[table])
    if complete:
        write_frames_table(frames_path, complete, table=table)
        report.files.append(frames_path)
    report.files.append(write_summary_csv(layout.table("summary.csv"), report.rows))
