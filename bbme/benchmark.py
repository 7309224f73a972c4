"""The benchmark runner behind ``bbme bench`` and the pytest-benchmark files in ``bench/``.

For every backend of the registry and each of its kernel variants, at each
named configuration (:data:`CONFIGS`), it measures:

* **pipeline**: whole frames, one stream: ``stream.run(frame, maps=False)``
  (upload, grey and downscale, block search, reduction, download) plus the
  host's obstacle step. ``download`` waits for the device, so the clock
  around a frame sees all of its work.
* **steps**: each step alone, the device synchronized after each, so the
  costly step is visible.
* **resident**: as *pipeline*, but with the frames already in device memory
  (:meth:`~bbme.backends.base.Stream.preload`); measured only for streams
  whose ``resident_preload`` is true. Elsewhere the pipeline figure includes
  the upload, and the report says so for GPU backends.
* **batch N**: at the paper's setting, N independent streams per call (as
  :class:`~bbme.BatchDetector` runs them), counted as ``N * calls / second``;
  also resident where the stream supports it.

Frames come from :class:`~bbme.synthetic.SyntheticClip` at the
configuration's size: a rotating set generated once, before any timing, and
walked forwards and backwards (0, 1, ..., n-1, n-2, ..., 1, 0, 1, ...) so
that consecutive frames are always neighbours in the clip and no frame
follows itself. Each measurement has a time budget: a slow backend (the
reference at 2160p takes seconds a frame) is timed on a few frames only.

The StereoBM pipeline (``opencv-stereobm``) and the NumPy reference
(``numpy``) are measured in the same run; every figure is also given as a
ratio to each of them at the same configuration and mode.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from importlib import metadata
from typing import Callable, Iterable, Sequence

import numpy as np

from . import __version__, reference
from .backends import backends as registry_backends
from .backends import get_backend, unavailable, variants as registry_variants
from .params import Params, check_int

__all__ = [
    "BenchConfig", "CONFIGS", "QUICK_CONFIGS", "PAPER", "REALTIME_FPS", "STEPS", "FrameFeeder",
    "StepDriver", "Measurement", "StepTiming", "Report", "bench_frames", "target_fps",
    "find_obstacles_for", "open_primed", "run_benchmarks", "format_report", "machine_info",
    "versions", "fail_below", "select_engines", "frames_to_time", "work_per_frame", "gpu_bound",
    "results_table", "summary_table", "steps_table", "targets_table",
]

#: The real-time floor every kernel backend must reach at the paper's setting.
REALTIME_FPS = 30.0
#: The comparison points, by backend family.
STEREOBM_FAMILY = "opencv-stereobm"
REFERENCE_FAMILY = "numpy"
#: Steps of one frame, in pipeline order; ``obstacles`` is the host's step 9.
STEPS = ("upload", "preprocess", "match", "reduce", "download", "advance", "obstacles")


@dataclass(frozen=True)
class BenchConfig:
    """One benchmark setting: input size and the detector's parameters.

    ``frames`` is the size of the rotating set of generated frames.
    """

    name: str
    width: int
    height: int
    scale: int
    block_size: int
    search_range: int
    frames: int = 16

    @property
    def params(self) -> Params:
        return Params(block_size=self.block_size, search_range=self.search_range, scale=self.scale)

    @property
    def geometry(self):
        return self.params.geometry((self.height, self.width, 3))

    @property
    def label(self) -> str:
        return (f"{self.width}x{self.height} scale {self.scale} "
                f"S={self.block_size} R={self.search_range}")


#: The named configurations: the paper's camera and three larger ones.
CONFIGS: dict[str, BenchConfig] = {
    "paper": BenchConfig("paper", 640, 480, 2, 8, 16),
    "720p": BenchConfig("720p", 1280, 720, 1, 16, 32),
    "1080p": BenchConfig("1080p", 1920, 1080, 1, 16, 32),
    # 8 frames of 25 MB keep the rotating set small; they still differ from frame to frame.
    "2160p": BenchConfig("2160p", 3840, 2160, 1, 16, 64, frames=8),
}
PAPER = "paper"
#: ``--quick``: the paper's setting and full HD, the two CPU targets.
QUICK_CONFIGS = ("paper", "1080p")
#: GPU targets, (config, mode without the batch size) -> fps.
GPU_TARGETS = {("1080p", "resident"): 2000.0, ("paper", "resident batch"): 10000.0,
               ("paper", "batch"): 10000.0}


#: Bound model of ``bench/NOTES.md`` for an H100-class GPU.
GPU_BANDWIDTH_BYTES_S = 3.0e12
GPU_LAUNCH_LATENCY_S = 4e-6  # 3-5 us per launch or copy, taken as 4
GPU_LAUNCHES_PER_CALL = 4  # preprocess, match, reduce, copy of the small results (then one wait)
GPU_INT32_OPS_S = 15e12  # 132 SMs x 64 INT32 lanes x ~1.8 GHz
OPS_PER_ABS_DIFF = 3  # subtract, absolute value, accumulate


def work_per_frame(config: BenchConfig) -> dict:
    """What one frame must cost at ``config``, whatever the kernel.

    Returns
    -------
    dict
        ``abs_diffs``: absolute differences of the exhaustive search (only
        candidates inside the previous frame); ``bytes``: device memory
        traffic that cannot be avoided with frames resident (read the BGR
        frame, write the processed frame, read the previous one, write and
        read back the motion field).
    """
    g = config.geometry
    s, r = g.block_size, g.search_range
    candidates = sum(1 for j in range(g.grid_width) for m in range(-r, r + 1)
                     if 0 <= j * s - m and j * s - m + s <= g.proc_width)
    proc = g.proc_height * g.proc_width
    grid = g.grid_height * g.grid_width
    return {"abs_diffs": candidates * g.grid_height * s * s,
            "bytes": g.height * g.width * g.channels + 2 * proc + 2 * 4 * grid}


def gpu_bound(config: BenchConfig, batch: int = 1) -> dict:
    """The fps bound of ``bench/NOTES.md``: memory traffic at full bandwidth plus launch latency.

    ``bound_fps`` counts memory and launches only; ``bound_fps_with_compute``
    takes the larger of the memory and the INT32 arithmetic time instead.
    """
    work = work_per_frame(config)
    memory_s = batch * work["bytes"] / GPU_BANDWIDTH_BYTES_S
    compute_s = batch * work["abs_diffs"] * OPS_PER_ABS_DIFF / GPU_INT32_OPS_S
    launch_s = GPU_LAUNCHES_PER_CALL * GPU_LAUNCH_LATENCY_S
    return {"batch": batch, "memory_us": memory_s * 1e6, "compute_us": compute_s * 1e6,
            "launch_us": launch_s * 1e6, "bound_fps": batch / (memory_s + launch_s),
            "bound_fps_with_compute": batch / (max(memory_s, compute_s) + launch_s)}


def target_fps(config: str, mode: str, kind: str) -> float:
    """The frame rate a row is held to: 30 fps, or the GPU targets of ``bench/NOTES.md``."""
    if kind == "gpu":
        key = (config, mode.rstrip("0123456789 ").strip())
        if key in GPU_TARGETS:
            return GPU_TARGETS[key]
    return REALTIME_FPS


@lru_cache(maxsize=1)
def _cached_frames(config: BenchConfig) -> np.ndarray:
    from .synthetic import SyntheticClip

    clip = SyntheticClip(config.frames, height=config.height, width=config.width, pan=2, seed=11)
    return np.stack([clip[i] for i in range(config.frames)])


def bench_frames(config: BenchConfig) -> np.ndarray:
    """The rotating set of ``config.frames`` generated frames, (n, H, W, 3) BGR uint8.

    Generated once per configuration (the last one is cached).
    """
    return _cached_frames(config)


class FrameFeeder:
    """Endless frames for ``batch`` streams from a rotating set, outside any timed region.

    Frames are walked forwards and backwards so that consecutive frames are
    always neighbours in the clip. Stream ``j`` of a batch runs ``3 j``
    frames ahead of stream 0, so the streams differ from one another.

    Parameters
    ----------
    frames : (n, H, W, 3) uint8
    batch : int
    """

    def __init__(self, frames: np.ndarray, batch: int = 1):
        n = len(frames)
        self.frames = frames
        self.batch = batch
        self.order = list(range(n)) + list(range(n - 2, 0, -1)) if n > 1 else [0]
        self.position = 0
        # Two buffers taken in turn: a batch being filled is never one a device may still read.
        self._buffers = [np.empty((batch,) + frames.shape[1:], np.uint8) for _ in range(2)] if batch > 1 else []
        self._turn = 0

    def index(self, offset: int = 0) -> int:
        return self.order[(self.position + offset) % len(self.order)]

    def next(self) -> np.ndarray:
        """The next frames, (batch, H, W, 3) uint8."""
        if self.batch == 1:
            out = self.frames[self.index()][None]
        else:
            out = self._buffers[self._turn]
            self._turn ^= 1
            for j in range(self.batch):
                out[j] = self.frames[self.index(3 * j)]
        self.position += 1
        return out

    def frame_sets(self, count: int) -> np.ndarray:
        """``count`` consecutive inputs, (count, batch, H, W, 3), for :meth:`Stream.preload`."""
        return np.stack([self.next().copy() for _ in range(count)])


def find_obstacles_for(config: BenchConfig) -> Callable:
    """The host's step 9 for one :class:`~bbme.result.StepOutputs` at ``config``."""
    params = config.params

    def find(out):
        return reference.find_obstacles(
            out.projection, out.column_top, out.column_bottom, block_size=params.block_size,
            scale=params.scale, min_column_blocks=params.min_column_blocks,
        )
    return find


def open_primed(backend_name: str, variant: str, config: BenchConfig, batch: int = 1):
    """Open a stream at ``config`` and give it its first frame.

    Returns
    -------
    (stream, feeder)
    """
    backend = get_backend(backend_name)
    stream = backend.open_stream(config.geometry, variant=variant, batch=batch)
    feeder = FrameFeeder(bench_frames(config), batch)
    first = stream.run(feeder.next(), maps=False)
    if first is not None:
        raise RuntimeError(f"{backend_name}/{variant}: the first frame of a stream must give no result")
    return stream, feeder


class StepDriver:
    """Runs a primed stream one step at a time, the device synchronized after each.

    ``prepare`` takes the next frames (untimed); then :meth:`step` runs the
    steps of :data:`STEPS` in order. With ``resident`` frames (preloaded set
    ``k`` per frame) the upload step is :meth:`Stream.use_preloaded`.
    """

    def __init__(self, stream, feeder: FrameFeeder, find: Callable, *, preloaded: int = 0):
        self.stream = stream
        self.feeder = feeder
        self.find = find
        self.preloaded = preloaded
        self._frames = None
        self._outputs = None
        self._count = 0

    def prepare(self) -> None:
        if not self.preloaded:
            self._frames = self.feeder.next()

    def step(self, name: str) -> None:
        stream = self.stream
        if name == "upload":
            if self.preloaded:
                stream.use_preloaded(self._count % self.preloaded)
            else:
                stream.upload(self._frames)
            self._count += 1
            stream.synchronize()
        elif name == "download":
            self._outputs = stream.download(False)
        elif name == "obstacles":
            for out in self._outputs:
                self.find(out)
        elif name in STEPS:
            getattr(stream, name)()
            stream.synchronize()
        else:
            raise ValueError(f"step must be one of {STEPS}, got {name!r}")

    def frame(self) -> None:
        """One whole frame, step by step."""
        self.prepare()
        for name in STEPS:
            self.step(name)


# -- results ----------------------------------------------------------------
@dataclass
class Measurement:
    """One row of the table: a backend and variant at a configuration and mode."""

    backend: str
    variant: str
    family: str
    kind: str
    exact: bool
    config: str
    mode: str
    batch: int
    frames_timed: int
    median_ms: float
    fps: float
    min_ms: float
    max_ms: float
    target_fps: float
    memory_start: dict
    memory_end: dict
    rss_start: int
    rss_end: int
    ratio_stereobm: float | None = None
    ratio_reference: float | None = None

    @property
    def target_met(self) -> bool:
        return self.fps >= self.target_fps

    @property
    def memory_constant(self) -> bool:
        return self.memory_start == self.memory_end

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(target_met=self.target_met, memory_constant=self.memory_constant,
                 memory_per_stream={k: v // self.batch for k, v in self.memory_end.items()})
        return d


@dataclass
class StepTiming:
    """Median milliseconds of each step alone, one stream."""

    backend: str
    variant: str
    config: str
    frames_timed: int
    median_ms: dict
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
    elapsed_s: float = 0.0
    config_objects: dict = field(default_factory=dict, repr=False)

    def targets(self) -> list[dict]:
        return _targets(self)

    def as_dict(self) -> dict:
        return {
            "bbme": __version__, "started": self.started, "command": self.command, "quick": self.quick,
            "elapsed_s": round(self.elapsed_s, 1), "settings": self.settings, "machine": self.machine,
            "versions": self.versions, "unavailable": self.unavailable, "configs": self.configs,
            "measurements": [m.as_dict() for m in self.measurements],
            "steps": [asdict(s) | {"costliest": s.costliest} for s in self.steps],
            "targets": self.targets(), "notes": self.notes, "errors": self.errors,
        }

    def write_json(self, path: str) -> None:
        with open(path, "w") as f:
            json.dump(self.as_dict(), f, indent=1)
            f.write("\n")


# -- machine and versions ---------------------------------------------------
def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages: other work on the machine skews every figure."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def machine_info(backend_names: Iterable[str] = ()) -> dict:
    """CPU model and cores, and the GPUs named by the backends' descriptions."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    gpus = []
    for name in backend_names:
        try:
            backend = get_backend(name)
        except Exception:
            continue
        if backend.kind == "gpu":
            gpus.append(f"{name}: {backend.description}")
    info = {"cpu": _cpu_model(), "logical_cores": os.cpu_count(), "usable_cores": usable,
            "platform": platform.platform(), "gpus": gpus, "load_average_start": _load_average()}
    try:
        import cv2

        info["opencv_threads"] = cv2.getNumThreads()
    except ImportError:
        pass
    return info


def versions() -> dict:
    """Versions of Python and the packages the backends run on (None where not installed)."""
    out = {"python": platform.python_version(), "bbme": __version__, "source": source_revision()}
    for key, dist in (("numpy", "numpy"), ("opencv", "opencv-python-headless"), ("warp", "warp-lang"),
                      ("pyopencl", "pyopencl"), ("pocl", "pocl-binary-distribution"),
                      ("pytest-benchmark", "pytest-benchmark")):
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    if out["opencv"] is None:
        try:
            import cv2

            out["opencv"] = cv2.__version__
        except ImportError:
            pass
    return out


def source_revision() -> str | None:
    """The git commit of the source tree being measured, with ``+dirty`` for uncommitted changes."""
    import subprocess

    here = os.path.dirname(os.path.abspath(__file__))
    try:
        commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
                               cwd=os.path.dirname(here), capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "") if commit else None


def _rss_bytes() -> int:
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


# -- timing -----------------------------------------------------------------
def _count(budget_s: float, per_frame_s: float, minimum: int, maximum: int, fixed: int | None) -> int:
    if fixed is not None:
        return fixed
    return max(minimum, min(maximum, int(budget_s / max(per_frame_s, 1e-6))))


def _time_frames(frame: Callable[[], None], count: int, before: Callable[[], None] = lambda: None) -> list[float]:
    times = []
    for _ in range(count):
        before()
        start = time.perf_counter()
        frame()
        times.append(time.perf_counter() - start)
    return times


def _warm_up(frame: Callable[[], None], budget_s: float, before: Callable[[], None] = lambda: None) -> float:
    """Run frames untimed until a tenth of the budget has passed, two at least; seconds per frame.

    The first frame may compile, allocate or wake a GPU's clocks, so the
    estimate is the median of the frames after it. A first frame slower than
    the whole budget is run once only (and is the estimate).
    """
    first = _time_frames(frame, 1, before)[0]
    if first > budget_s:
        return first
    times, spent = [], first
    while len(times) < 1 or spent < budget_s / 10:
        times += _time_frames(frame, 1, before)
        spent += times[-1]
    return statistics.median(times)


@dataclass
class _Settings:
    seconds: float
    frames: int | None
    batch: int
    max_frames: int = 2000


def _measure_engine(report: Report, name: str, variant: str, config: BenchConfig, s: _Settings,
                    log: Callable[[str], None]) -> None:
    backend = get_backend(name)
    find = find_obstacles_for(config)
    common = dict(backend=name, variant=variant, family=backend.family, kind=backend.kind,
                  exact=bool(backend.exact), config=config.name)

    def record(mode, batch, times, memory_start, memory_end, rss_start, rss_end):
        median = statistics.median(times)
        report.measurements.append(Measurement(
            **common, mode=mode, batch=batch, frames_timed=len(times), median_ms=median * 1e3,
            fps=batch / median, min_ms=min(times) * 1e3, max_ms=max(times) * 1e3,
            target_fps=target_fps(config.name, mode, backend.kind),
            memory_start=memory_start, memory_end=memory_end, rss_start=rss_start, rss_end=rss_end,
        ))
        log(f"  {name}/{variant} {config.name} {mode}: {batch / median:.1f} fps "
            f"({median * 1e3:.2f} ms, {len(times)} frames)")

    for batch in ([1, s.batch] if config.name == PAPER and s.batch > 1 else [1]):
        stream, feeder = open_primed(name, variant, config, batch)
        try:
            label = "pipeline" if batch == 1 else f"batch {batch}"
            memory_start = stream.memory()
            holder = {}

            def before():
                holder["frames"] = feeder.next()

            def whole():
                for out in stream.run(holder["frames"], maps=False):
                    find(out)

            per_frame = _warm_up(whole, s.seconds, before)
            count = _count(s.seconds, per_frame, 2, s.max_frames, s.frames)
            rss_start = _rss_bytes()
            times = _time_frames(whole, count, before)
            record(label, batch, times, memory_start, stream.memory(), rss_start, _rss_bytes())

            if batch == 1:
                driver = StepDriver(stream, feeder, find)
                count = _count(s.seconds / 2, per_frame, 1, s.max_frames, s.frames)
                per_step = {step: [] for step in STEPS}
                for _ in range(count):
                    driver.prepare()
                    for step in STEPS:
                        start = time.perf_counter()
                        driver.step(step)
                        per_step[step].append(time.perf_counter() - start)
                report.steps.append(StepTiming(
                    backend=name, variant=variant, config=config.name, frames_timed=count,
                    median_ms={k: statistics.median(v) * 1e3 for k, v in per_step.items()},
                ))

            if stream.resident_preload:
                sets = min(len(feeder.order), 8 if batch == 1 else 4)
                stream.preload(feeder.frame_sets(sets))
                resident_start = stream.memory()
                driver = StepDriver(stream, feeder, find, preloaded=sets)
                per_frame = _warm_up(driver.frame, s.seconds)
                count = _count(s.seconds, per_frame, 2, s.max_frames, s.frames)
                rss_start = _rss_bytes()
                times = _time_frames(driver.frame, count)
                record("resident" if batch == 1 else f"resident batch {batch}", batch, times,
                       resident_start, stream.memory(), rss_start, _rss_bytes())
            elif backend.kind == "gpu" and batch == 1:
                report.notes.append(f"{name}/{variant}: frames cannot be kept resident on the device; "
                                    f"its pipeline figures include the upload")
        finally:
            stream.close()


def _ratios(report: Report) -> None:
    """Fill each row's ratios to StereoBM and to the reference at the same config and mode."""
    def baseline(family, m):
        same = [b for b in report.measurements if b.family == family and b.config == m.config]
        for b in same:
            if b.mode == m.mode:
                return b
        # Host baselines have no resident mode: their frames are resident already.
        plain = m.mode.replace("resident", "").strip() or "pipeline"
        for b in same:
            if b.mode == plain:
                return b
        return None

    for m in report.measurements:
        for family, attr in ((STEREOBM_FAMILY, "ratio_stereobm"), (REFERENCE_FAMILY, "ratio_reference")):
            b = baseline(family, m)
            setattr(m, attr, m.fps / b.fps if b is not None else None)


def _is_kernel(m: Measurement) -> bool:
    return m.exact and m.family != REFERENCE_FAMILY


def _targets(report: Report) -> list[dict]:
    """The stated targets, each with what was measured and whether it is met."""
    out = []
    rows = report.measurements

    def best(config, modes, kind=None):
        found = [m for m in rows if _is_kernel(m) and m.config == config and m.mode in modes
                 and (kind is None or m.kind == kind)]
        return max(found, key=lambda m: m.fps) if found else None

    def add(name, required, measured, met, row=None, bound=None):
        entry = {"target": name, "required": required, "measured": measured,
                 "met": met, "by": f"{row.backend}/{row.variant} ({row.mode})" if row else None}
        if bound is not None and row is not None:
            entry.update(bound_fps=round(bound["bound_fps"]), fraction_of_bound=round(row.fps / bound["bound_fps"], 4),
                         fraction_of_bound_with_compute=round(row.fps / bound["bound_fps_with_compute"], 4))
        out.append(entry)

    def bound_of(row):
        config = report.config_objects.get(row.config)
        return gpu_bound(config, row.batch) if config is not None else None

    kernels = [m for m in rows if _is_kernel(m) and m.config == PAPER and m.mode == "pipeline"]
    if kernels:
        slowest = min(kernels, key=lambda m: m.fps)
        add(f"every kernel backend >= {REALTIME_FPS:.0f} fps at the paper setting (pipeline)",
            REALTIME_FPS, round(slowest.fps, 1), slowest.fps >= REALTIME_FPS, slowest)
    for config, fps_floor in ((PAPER, None), ("1080p", REALTIME_FPS)):
        b = best(config, ("pipeline",), "cpu")
        if b is None:
            continue
        if fps_floor is not None:
            add(f"best CPU backend >= {fps_floor:.0f} fps at {config}", fps_floor, round(b.fps, 1),
                b.fps >= fps_floor, b)
        if b.ratio_stereobm is not None:
            add(f"best CPU backend >= 3x StereoBM at {config}", 3.0, round(b.ratio_stereobm, 2),
                b.ratio_stereobm >= 3.0, b)
    gpu_1080 = best("1080p", ("resident", "pipeline"), "gpu")
    if gpu_1080 is not None:
        add("GPU >= 2000 fps, one 1920x1080 stream, frames resident", 2000.0, round(gpu_1080.fps, 1),
            gpu_1080.fps >= 2000.0 and gpu_1080.mode == "resident", gpu_1080, bound_of(gpu_1080))
    gpu_batch = [m for m in rows if _is_kernel(m) and m.kind == "gpu" and m.config == PAPER and m.batch > 1]
    if gpu_batch:
        b = max(gpu_batch, key=lambda m: m.fps)
        add("GPU >= 10000 fps, batched 640x480 streams", 10000.0, round(b.fps, 1), b.fps >= 10000.0, b,
            bound_of(b))
    for m in rows:
        if not m.memory_constant:
            add(f"memory constant over the stream ({m.backend}/{m.variant} {m.config} {m.mode})",
                m.memory_start, m.memory_end, False, m)
    return out


def fail_below(report: Report, fps: float) -> list[Measurement]:
    """Exact kernel rows (not the reference, not comparison engines) below ``fps`` at the paper setting."""
    return [m for m in report.measurements
            if _is_kernel(m) and m.config == PAPER and m.mode == "pipeline" and m.fps < fps]


# -- the run ------------------------------------------------------------------
def _split(values, what: str, allowed: Sequence[str] | None = None) -> list[str] | None:
    if values is None:
        return None
    if isinstance(values, str):
        values = [values]
    out = [v.strip() for item in values for v in str(item).split(",") if v.strip()]
    if not out:
        raise ValueError(f"{what} must name at least one, got {values!r}")
    if allowed is not None:
        bad = [v for v in out if v not in allowed]
        if bad:
            raise ValueError(f"{what} must be among {list(allowed)}, got {bad}")
    return out


def select_engines(backends=None, variants=None) -> tuple[list[str], list[tuple[str, str]]]:
    """The backends and (backend, variant) pairs to measure.

    Parameters
    ----------
    backends : str, list of str or None
        Backend names (comma-separated in a string); default every backend
        usable here. A name that is an alias of one already listed (the same
        backend object) is dropped: one row per device.
    variants : str, list of str or None
        Only these kernel variants; each must be a variant of some listed backend.

    Returns
    -------
    (names, engines)
        Kernel backends first, then comparison engines, then the reference.
    """
    names = _split(backends, "backends") or registry_backends()
    seen, unique = [], []
    for name in names:
        backend = get_backend(name)  # an unknown or unusable name raises here, before any timing
        if not any(backend is other for other in seen):
            seen.append(backend)
            unique.append(name)
    names = sorted(unique, key=lambda n: (get_backend(n).family == REFERENCE_FAMILY, not get_backend(n).exact))
    chosen = _split(variants, "variants")
    if chosen is not None:
        known = {v for name in names for v in registry_variants(name)}
        missing = [v for v in chosen if v not in known]
        if missing:
            raise ValueError(f"variants must be variants of {names} (any of {sorted(known)}), got {missing}")
    engines = [(name, v) for name in names for v in registry_variants(name) if chosen is None or v in chosen]
    return names, engines


def frames_to_time(frame: Callable[[], None], budget_s: float, *, minimum: int = 2, maximum: int = 2000,
                   before: Callable[[], None] = lambda: None) -> int:
    """Warm up with :func:`_warm_up` and return how many frames fit ``budget_s`` (at least ``minimum``)."""
    return _count(budget_s, _warm_up(frame, budget_s, before), minimum, maximum, None)


def run_benchmarks(*, configs=None, backends=None, variants=None, quick: bool = False,
                   seconds: float | None = None, frames: int | None = None, batch: int = 16,
                   custom_configs: dict[str, BenchConfig] | None = None,
                   log: Callable[[str], None] | None = None, command: list | None = None) -> Report:
    """Measure every backend x variant x configuration.

    Parameters
    ----------
    configs : list of str or None
        Names from :data:`CONFIGS` (or ``custom_configs``); default all, or
        :data:`QUICK_CONFIGS` with ``quick``.
    backends : list of str or None
        Backend names; default every backend usable here (``bbme.backends()``).
    variants : list of str or None
        Only these kernel variants (of the backends that have them).
    quick : bool
        Short budgets (CI): 0.4 s a measurement instead of 1.5 s.
    seconds : float or None
        Time budget of each measurement (a mode of a backend, variant and config).
    frames : int or None
        Time exactly this many frames per measurement instead.
    batch : int
        Streams of the batched mode at the paper setting (1: no batched mode).
    custom_configs : dict or None
        Extra configurations by name (tests use tiny ones).
    log : callable or None
        Progress lines go here (default: none).

    Returns
    -------
    Report
    """
    all_configs = dict(CONFIGS)
    all_configs.update(custom_configs or {})
    config_names = _split(configs, "configs", list(all_configs)) or list(QUICK_CONFIGS if quick else CONFIGS)
    batch = check_int("batch", batch, minimum=1)
    if frames is not None:
        frames = check_int("frames", frames, minimum=1)
    if seconds is None:
        seconds = 0.4 if quick else 1.5
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not seconds > 0:
        raise ValueError(f"seconds must be a positive number, got {seconds!r}")
    log = log or (lambda line: None)

    names, engines = select_engines(backends, variants)

    settings = _Settings(seconds=float(seconds), frames=frames, batch=batch)
    report = Report(
        started=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        command=list(command) if command is not None else list(sys.argv), quick=quick,
        settings={"seconds_per_measurement": settings.seconds, "frames": frames, "batch": batch,
                  "configs": config_names, "engines": [f"{n}/{v}" for n, v in engines]},
        machine=machine_info(names), versions=versions(),
        unavailable=unavailable() if backends is None else {},
        configs={c: asdict(all_configs[c]) | {"label": all_configs[c].label, "work": work_per_frame(all_configs[c])}
                 for c in config_names},
        config_objects={c: all_configs[c] for c in config_names},
    )
    started = time.perf_counter()
    for config_name in config_names:
        config = all_configs[config_name]
        log(f"{config_name}: {config.label}, generating {config.frames} frames")
        bench_frames(config)
        for name, variant in engines:
            try:
                _measure_engine(report, name, variant, config, settings, log)
            except Exception as exc:  # one failing engine must not hide the others' figures
                report.errors.append(f"{name}/{variant} at {config_name}: {type(exc).__name__}: {exc}")
                log(f"  {name}/{variant} {config_name}: FAILED: {type(exc).__name__}: {exc}")
    _cached_frames.cache_clear()
    report.machine["load_average_end"] = _load_average()
    _ratios(report)
    report.elapsed_s = time.perf_counter() - started
    return report


# -- output -------------------------------------------------------------------
def _markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]], right: set[int]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) if i in right else c.ljust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths))) + " |"

    rule = "|" + "|".join(("-" * (w + 1) + ":") if i in right else ("-" * (w + 2))
                          for i, w in enumerate(widths)) + "|"
    return "\n".join([line(header), rule] + [line(r) for r in rows])


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}x"


def _mib(n: int) -> str:
    return f"{n / 2**20:.1f}"


def results_table(report: Report) -> str:
    """The main table, markdown."""
    header = ["backend", "variant", "config", "mode", "fps", "ms/frame", "vs StereoBM", "vs reference",
              "target fps", "met", "MiB/stream dev", "host", "constant"]
    rows = []
    for m in report.measurements:
        per_stream = {k: v // m.batch for k, v in m.memory_end.items()}
        rows.append([m.backend, m.variant, m.config, m.mode, f"{m.fps:.1f}", f"{m.median_ms / m.batch:.3f}",
                     _ratio(m.ratio_stereobm), _ratio(m.ratio_reference), f"{m.target_fps:.0f}",
                     "yes" if m.target_met else "NO", _mib(per_stream.get("device", 0)),
                     _mib(per_stream.get("host", 0)), "yes" if m.memory_constant else "NO"])
    return _markdown_table(header, rows, right={4, 5, 6, 7, 8, 10, 11})


def summary_table(report: Report) -> str:
    """One row per backend and variant, one column per configuration: pipeline fps (x StereoBM), markdown."""
    configs = list(report.configs)
    batched = sorted({m.mode for m in report.measurements if m.batch > 1 and m.config == PAPER})
    engines = list(dict.fromkeys((m.backend, m.variant) for m in report.measurements))
    header = ["backend", "variant"] + configs + [f"{PAPER} {mode}" for mode in batched]
    rows = []
    for backend, variant in engines:
        cells = [backend, variant]
        for config, mode in [(c, "pipeline") for c in configs] + [(PAPER, mode) for mode in batched]:
            m = next((m for m in report.measurements if (m.backend, m.variant, m.config, m.mode)
                      == (backend, variant, config, mode)), None)
            if m is None:
                cells.append("-")
            elif m.ratio_stereobm is None or m.family == STEREOBM_FAMILY:
                cells.append(f"{m.fps:.1f}")
            else:
                cells.append(f"{m.fps:.1f} ({m.ratio_stereobm:.1f}x)")
        rows.append(cells)
    return _markdown_table(header, rows, right=set(range(2, len(header))))


def steps_table(report: Report) -> str:
    """Milliseconds per step, one stream, markdown."""
    header = ["backend", "variant", "config"] + list(STEPS) + ["costliest"]
    rows = [[s.backend, s.variant, s.config] + [f"{s.median_ms[k]:.3f}" for k in STEPS] + [s.costliest]
            for s in report.steps]
    return _markdown_table(header, rows, right=set(range(3, 3 + len(STEPS))))


def targets_table(report: Report) -> str:
    rows = [[t["target"], str(t["required"]), str(t["measured"]), "yes" if t["met"] else "NO", t["by"] or "-",
             f"{t['fraction_of_bound']:.1%} of {t['bound_fps']}" if "bound_fps" in t else "-"]
            for t in report.targets()]
    return _markdown_table(["target", "required", "measured", "met", "by", "of the GPU bound"], rows,
                           right={1, 2, 5})


def format_report(report: Report, *, markdown: bool = False) -> str:
    """The tables as text: the results, the steps, the targets, then notes and errors.

    With ``markdown``, headed by the command, machine and versions (for ``bench/results/``).
    """
    parts = []
    if markdown:
        mach, ver = report.machine, report.versions
        parts += [
            f"# bbme bench, {report.started}", "",
            f"Command: `{' '.join(report.command)}`", "",
            f"Machine: {mach['cpu']}, {mach['usable_cores']} usable cores of {mach['logical_cores']}, "
            f"{mach['platform']}" + (f"; GPUs: {'; '.join(mach['gpus'])}" if mach["gpus"] else "; no GPU"),
            "", "Versions: " + ", ".join(f"{k} {v}" for k, v in ver.items()), "",
            f"OpenCV threads: {mach.get('opencv_threads', '-')} (OpenCV's default). Load average (1, 5, 15 min) "
            f"at the start {mach.get('load_average_start')}, at the end {mach.get('load_average_end')}.", "",
        ]
    parts.append("Configurations: " + "; ".join(f"{name} = {c['label']}" for name, c in report.configs.items()))
    parts.append(f"Each figure: median over the timed frames, {report.settings['seconds_per_measurement']} s "
                 f"budget per measurement; fps counts frames of all streams.")
    parts += ["", "Whole pipeline (upload to obstacles):", "", results_table(report)]
    if report.measurements:
        parts += ["", "Summary: fps per configuration, one stream (and batched at the paper setting); "
                      "in brackets the ratio to the StereoBM pipeline in the same run:", "", summary_table(report)]
    if report.steps:
        parts += ["", "Milliseconds per step (one stream, device synchronized after each step):", "",
                  steps_table(report)]
    if report.targets():
        parts += ["", "Targets:", "", targets_table(report)]
    for title, lines in (("Notes", report.notes), ("Unavailable here",
                         [f"{k}: {v}" for k, v in report.unavailable.items()]), ("Errors", report.errors)):
        if lines:
            parts += ["", f"{title}:"] + [f"- {line}" for line in lines]
    parts += ["", f"Measured in {report.elapsed_s:.0f} s."]
    return "\n".join(parts)
