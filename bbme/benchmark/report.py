"""What a run measured: rows (:class:`Measurement`), step times, and the run's record (:class:`Report`)."""

from __future__ import annotations

import json
import statistics
from dataclasses import asdict, dataclass, field, fields

from .. import __version__
from .timing import Timing

__all__ = ["Measurement", "StepTiming", "Report", "REFERENCE_FAMILY", "STEREOBM_FAMILY", "merge_runs",
           "fill_ratios", "is_kernel"]

REFERENCE_FAMILY = "numpy"
STEREOBM_FAMILY = "opencv-stereobm"


@dataclass
class Measurement:
    """One row: an engine (backend and variant) at a configuration, in one mode.

    ``mode`` is ``pipeline`` (the stream's steps and the obstacle step, paper
    rule, maps off), ``detector`` (``Detector.process`` with ``preset`` and
    ``maps``), ``resident`` (frames preloaded on the device), or ``batch N``
    / ``resident batch N`` (N streams a call). ``load`` is the number of other
    processes keeping a core busy meanwhile. Times are per call (of ``batch``
    frames); with several runs, each figure is the median over the runs and
    ``fps_runs`` holds every run's.
    """

    backend: str
    variant: str
    family: str
    kind: str
    exact: bool
    comparison: bool
    config: str
    mode: str
    batch: int
    search: str
    frames_timed: int
    median_ms: float
    p50_ms: float
    p99_ms: float
    min_ms: float
    max_ms: float
    fps: float
    target_fps: float
    memory_start: dict
    memory_end: dict
    rss_start: int
    rss_end: int
    preset: str | None = None
    maps: bool | None = None
    load: int = 0
    frames: str = "host"
    device_ms: float | None = None
    fps_runs: list = field(default_factory=list)
    ratios: dict = field(default_factory=dict)

    @classmethod
    def from_timing(cls, timing: Timing, batch: int, **fields) -> "Measurement":
        fps = batch * 1e3 / timing.median_ms
        return cls(batch=batch, frames_timed=timing.count, median_ms=timing.median_ms, p50_ms=timing.p50_ms,
                   p99_ms=timing.p99_ms, min_ms=timing.min_ms, max_ms=timing.max_ms, fps=fps, fps_runs=[fps],
                   **fields)

    @property
    def key(self) -> tuple:
        return (self.backend, self.variant, self.config, self.mode, self.preset, self.maps, self.load)

    @property
    def target_met(self) -> bool:
        return self.fps >= self.target_fps

    @property
    def memory_constant(self) -> bool:
        return self.memory_start == self.memory_end

    @property
    def spread(self) -> tuple[float, float]:
        """The slowest and fastest run's fps."""
        return min(self.fps_runs), max(self.fps_runs)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(target_met=self.target_met, memory_constant=self.memory_constant, runs=len(self.fps_runs),
                 memory_per_stream={k: v // self.batch for k, v in self.memory_end.items()})
        return d


def is_kernel(m: Measurement) -> bool:
    """A bit-exact kernel backend's row: not the reference, not a comparison engine."""
    return m.exact and not m.comparison and m.family != REFERENCE_FAMILY


def merge_runs(rows: list[Measurement]) -> list[Measurement]:
    """One row per key from the rows of several runs: each figure the median over the runs.

    Memory is the first run's at the start and the last run's at the end, so
    a stream that grows shows it; the fastest and slowest calls are over all runs.
    """
    groups: dict[tuple, list[Measurement]] = {}
    for m in rows:
        groups.setdefault(m.key, []).append(m)
    merged = []
    for runs in groups.values():
        first = runs[0]
        if len(runs) == 1:
            merged.append(first)
            continue
        devices = [r.device_ms for r in runs if r.device_ms is not None]
        merged.append(Measurement(**{
            **asdict(first),
            "frames_timed": sum(r.frames_timed for r in runs),
            "median_ms": statistics.median(r.median_ms for r in runs),
            "p50_ms": statistics.median(r.p50_ms for r in runs),
            "p99_ms": statistics.median(r.p99_ms for r in runs),
            "min_ms": min(r.min_ms for r in runs), "max_ms": max(r.max_ms for r in runs),
            "fps": statistics.median(r.fps for r in runs), "fps_runs": [r.fps for r in runs],
            "memory_end": runs[-1].memory_end, "rss_end": runs[-1].rss_end,
            "device_ms": statistics.median(devices) if devices else None,
        }))
    return merged


def _baseline_mode(mode: str) -> str:
    """Host engines have no resident mode: their frames are on their device (the host) already."""
    return mode.replace("resident", "").strip() or "pipeline"


def fill_ratios(rows: list[Measurement]) -> None:
    """Set each row's ``ratios``: its fps over each comparison engine's and the reference's in the same
    configuration, mode (resident rows against the host rows), preset, maps and load."""
    baselines = [m for m in rows if m.comparison or m.family == REFERENCE_FAMILY]
    for m in rows:
        m.ratios = {}
        for b in baselines:
            if b.family in m.ratios:
                continue
            if (b.config, b.preset, b.maps, b.load) == (m.config, m.preset, m.maps, m.load) \
                    and b.mode == _baseline_mode(m.mode) and b.fps > 0:
                m.ratios[b.family] = m.fps / b.fps


@dataclass
class StepTiming:
    """Median milliseconds of each step alone, one stream; ``device_ms`` on the device's own clock."""

    backend: str
    variant: str
    config: str
    frames_timed: int
    median_ms: dict
    device_ms: dict | None = None
    resident: bool = False

    @property
    def costliest(self) -> str:
        return max(self.median_ms, key=self.median_ms.get)


@dataclass
class Report:
    started: str
    command: list
    quick: bool
    settings: dict
    machine: dict
    versions: dict
    unavailable: dict
    configs: dict
    measurements: list = field(default_factory=list)
    steps: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    errors: list = field(default_factory=list)
    copy_bandwidth: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    config_objects: dict = field(default_factory=dict, repr=False)

    def targets(self) -> list[dict]:
        from .targets import evaluate_targets

        return evaluate_targets(self)

    def as_dict(self) -> dict:
        return {
            "bbme": __version__, "started": self.started, "command": self.command, "quick": self.quick,
            "elapsed_s": round(self.elapsed_s, 1), "settings": self.settings, "machine": self.machine,
            "versions": self.versions, "unavailable": self.unavailable, "configs": self.configs,
            "copy_bandwidth": self.copy_bandwidth,
            "measurements": [m.as_dict() for m in self.measurements],
            "steps": [asdict(s) | {"costliest": s.costliest} for s in self.steps],
            "targets": self.targets(), "notes": self.notes, "errors": self.errors,
        }

    @classmethod
    def from_dict(cls, record: dict) -> "Report":
        """The report that :meth:`as_dict` wrote (a run's ``--json``), to tabulate again.

        The rows keep their ratios; the targets and the memory per stream that
        ``as_dict`` derives are computed again from them. A configuration that
        ``bench/specs`` no longer names loses only its copy bound.
        """
        from .specs import configs as named_configs

        def build(kind, entry):
            return kind(**{f.name: entry[f.name] for f in fields(kind) if f.name in entry})

        known = named_configs()
        return cls(
            **{name: record[name] for name in ("started", "command", "quick", "settings", "machine", "versions",
                                               "unavailable", "configs", "notes", "errors", "copy_bandwidth",
                                               "elapsed_s")},
            measurements=[build(Measurement, m) for m in record["measurements"]],
            steps=[build(StepTiming, s) for s in record["steps"]],
            config_objects={name: known[name] for name in record["configs"] if name in known},
        )

    def write_json(self, path: str) -> None:
        with open(path, "w") as f:
            json.dump(self.as_dict(), f, indent=1)
            f.write("\n")
