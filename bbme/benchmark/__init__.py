"""The benchmark behind ``bbme bench`` and the pytest-benchmark files in ``bench/``.

For every backend of the registry and each of its kernel variants, at each
configuration of ``bench/specs/configs.json``, it times the stream's
pipeline, each step alone, frames preloaded on the device, batches of
streams, and whole ``Detector.process`` calls per preset (with the maps and
without, and with other processes keeping cores busy): fps, latency p50 and
p99 per call, and device time from the device's own events. The comparison
engines (StereoBM, the same SAD search in OpenCV primitives, DIS optical
flow) and the NumPy reference run in the same run, and every row is also
given as a ratio to each. Targets are data too (``bench/specs/targets.json``).

By concern:

* :mod:`.specs`: configurations, targets and the bound model, read from ``bench/specs/``;
* :mod:`.frames`: generated and real-clip frames, fed in neighbouring order;
* :mod:`.timing`: the host clock, percentiles, device clocks, busy cores;
* :mod:`.engines` and :mod:`.measure`: what is run and how each mode is measured;
* :mod:`.runner`: a whole run, in interleaved rounds;
* :mod:`.machine`: the machine, the versions, the measured copy bandwidth;
* :mod:`.report`, :mod:`.targets`, :mod:`.tables`, :mod:`.bounds`: rows, targets, text and bounds.
"""

from __future__ import annotations

from .bounds import gpu_bound, work_per_frame
from .engines import DEVICE_STEPS, STEPS, StepDriver, find_obstacles_for, open_primed, select_engines
from .frames import ClipUnavailable, FrameFeeder, bench_frames
from .machine import copy_bandwidth, machine_info, versions
from .report import REFERENCE_FAMILY, STEREOBM_FAMILY, Measurement, Report, StepTiming, is_kernel
from .runner import run_benchmarks
from .specs import BenchConfig, configs, default_batch, paper_config, quick_configs
from .tables import format_report, results_table, searches_table, steps_table, summary_table, targets_table
from .targets import evaluate_targets, fail_below, row_target
from .timing import Timing, busy_cores, device_clock, frames_to_time

__all__ = [
    "BenchConfig", "CONFIGS", "QUICK_CONFIGS", "PAPER", "STEPS", "DEVICE_STEPS", "FrameFeeder", "StepDriver",
    "Measurement", "StepTiming", "Report", "Timing", "ClipUnavailable", "bench_frames", "row_target",
    "target_fps", "find_obstacles_for", "open_primed", "run_benchmarks", "format_report", "machine_info",
    "versions", "copy_bandwidth", "fail_below", "evaluate_targets", "select_engines", "frames_to_time",
    "work_per_frame", "gpu_bound", "results_table", "summary_table", "searches_table", "steps_table",
    "targets_table", "device_clock", "busy_cores", "is_kernel", "REFERENCE_FAMILY", "STEREOBM_FAMILY",
    "default_batch",
]

#: The named configurations of ``bench/specs/configs.json``.
CONFIGS: dict[str, BenchConfig] = configs()
#: ``--quick``'s configurations.
QUICK_CONFIGS: tuple[str, ...] = tuple(quick_configs())
#: The paper's setting.
PAPER: str = paper_config()


def target_fps(config: str, mode: str, kind: str) -> float:
    """The fps a row is held to (``bench/specs/targets.json``'s ``row_targets``)."""
    return row_target(config, mode, kind)
