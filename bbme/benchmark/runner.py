"""A whole benchmark run: every engine at every configuration, repeated in interleaved rounds."""

from __future__ import annotations

import datetime
import sys
import time
from dataclasses import asdict
from typing import Callable

from ..backends import unavailable
from ..params import check_int
from .bounds import work_per_frame
from .engines import select_engines, split_names
from .frames import ClipUnavailable, bench_frames, forget_frames
from .machine import copy_bandwidth, load_average, machine_info, versions
from .measure import Settings, measure_engine
from .report import Report, fill_ratios, merge_runs
from .specs import BenchConfig, configs as named_configs, default_batch, default_configs, quick_configs

__all__ = ["run_benchmarks"]


def run_benchmarks(*, configs=None, backends=None, variants=None, quick: bool = False,
                   seconds: float | None = None, frames: int | None = None, batch: int | None = None,
                   repeats: int = 1, data=None, custom_configs: dict[str, BenchConfig] | None = None,
                   log: Callable[[str], None] | None = None, command: list | None = None) -> Report:
    """Measure every backend x variant x configuration.

    Parameters
    ----------
    configs : list of str or None
        Names of ``bench/specs/configs.json`` (or ``custom_configs``); default
        its ``default`` list, or its ``quick`` list with ``quick``.
    backends : list of str or None
        Backend names; default every backend usable here (``bbme.backends()``).
    variants : list of str or None
        Only these kernel variants (of the backends that have them).
    quick : bool
        Short budgets (CI): 0.4 s a measurement instead of 1.5 s, no maps=False
        detector rows, no busy cores.
    seconds : float or None
        Time budget of each measurement.
    frames : int or None
        Time exactly this many calls per measurement instead.
    batch : int or None
        Streams of the batched mode at the paper setting (1: none); default the spec's.
    repeats : int
        Rounds: every measurement of the run is taken this many times, round
        after round (so that a machine's changing load weighs on every engine
        alike); each row's figures are then the median over the rounds.
    data : path or None
        The data folder of the real clips (configurations with a ``clip``); where
        it or the clip is missing, those configurations are skipped with a note.
    custom_configs : dict or None
        Extra configurations by name (tests use tiny ones).
    log : callable or None
        Progress lines go here (default: none).

    Returns
    -------
    Report
    """
    all_configs = named_configs()
    all_configs.update(custom_configs or {})
    config_names = split_names(configs, "configs", list(all_configs)) or (quick_configs() if quick else default_configs())
    batch = check_int("batch", default_batch() if batch is None else batch, minimum=1)
    repeats = check_int("repeats", repeats, minimum=1)
    if frames is not None:
        frames = check_int("frames", frames, minimum=1)
    if seconds is None:
        seconds = 0.4 if quick else 1.5
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not seconds > 0:
        raise ValueError(f"seconds must be a positive number, got {seconds!r}")
    log = log or (lambda line: None)
    names, engines = select_engines(backends, variants)

    settings = Settings(seconds=float(seconds), frames=frames, batch=batch, quick=quick)
    report = Report(
        started=datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        command=list(command) if command is not None else list(sys.argv), quick=quick,
        settings={"seconds_per_measurement": settings.seconds, "frames": frames, "batch": batch,
                  "repeats": repeats, "configs": config_names, "engines": [f"{n}/{v}" for n, v in engines]},
        machine=machine_info(names), versions=versions(),
        unavailable={} if backends is not None else unavailable(),
        configs={c: asdict(all_configs[c]) | {"label": all_configs[c].label, "work": work_per_frame(all_configs[c])}
                 for c in config_names},
        config_objects={c: all_configs[c] for c in config_names},
    )
    started = time.perf_counter()
    report.copy_bandwidth = copy_bandwidth(names)
    rows, load_by_round = [], []
    for round_index in range(repeats):
        load_by_round.append(load_average())
        for config_name in config_names:
            config = all_configs[config_name]
            log(f"{config_name}: {config.label}" + (f" (round {round_index + 1} of {repeats})" if repeats > 1 else ""))
            try:
                frames_set = bench_frames(config, data)
            except ClipUnavailable as exc:
                if round_index == 0:
                    report.notes.append(f"{config_name}: not measured: {exc}")
                    log(f"  skipped: {exc}")
                continue
            for name, variant in engines:
                try:
                    found = measure_engine(name, variant, config, frames_set, settings, log)
                except Exception as exc:  # one failing engine must not hide the others' figures
                    report.errors.append(f"{name}/{variant} at {config_name}: {type(exc).__name__}: {exc}")
                    log(f"  {name}/{variant} {config_name}: FAILED: {type(exc).__name__}: {exc}")
                    continue
                rows += found.measurements
                if round_index == 0:
                    report.steps += found.steps
                    report.notes += found.notes
        forget_frames()
    report.machine["load_average_rounds"] = load_by_round
    report.machine["load_average_end"] = load_average()
    report.measurements = merge_runs(rows)
    fill_ratios(report.measurements)
    report.elapsed_s = time.perf_counter() - started
    return report
