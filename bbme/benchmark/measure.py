"""Measuring one engine at one configuration, in every mode the configuration asks for.

Modes (rows of the table):

* ``pipeline``: ``stream.run(frames, maps=False)`` and the host's obstacle
  step (the paper's rule), one stream, host frames; ``download`` waits, so
  the clock sees all of a frame's work. Device time beside it where the
  device has a clock of its own (:func:`~bbme.benchmark.timing.device_clock`):
  from a mark before the upload to a mark after the reduction.
* steps: each step alone, the device synchronized after each (its own
  table), on the host's clock and the device's.
* ``resident``: frames preloaded in device memory
  (:meth:`~bbme.backends.base.Stream.preload`), where the stream keeps them there.
* ``batch N`` (and ``resident batch N``): N streams a call at the paper setting.
* ``detector``: ``Detector(preset=..., maps=...).process(frame)``, the whole
  public pipeline with the preset's host stages (tracking included), one row
  per setting the configuration lists, and again with other processes keeping
  cores busy (``load``).
* ``detector pipelined``: the same through ``submit(frame)`` and
  ``collect()`` of the frame before, one frame in flight (what
  ``Detector.pipelined`` does), so that the host stages of one frame overlap
  the device's work on the next. A call's time gives the fps; a frame's
  result comes at the end of the next call, so its latency (p50, p99) is
  that of two consecutive calls.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass
from typing import Callable

from ..backends import get_backend
from .engines import DEVICE_STEPS, STEPS, StepDriver, find_obstacles_for, open_primed
from .frames import FrameFeeder
from .machine import rss_bytes
from .report import Measurement, StepTiming
from .specs import BenchConfig, DetectorSetting, paper_config
from .targets import row_target
from .timing import Timing, busy_cores, device_clock, frame_count, time_calls, warm_up

__all__ = ["Settings", "measure_engine", "DEVICE_FRAMES"]

#: Frames of a device-clock pass (markers cost a little, so it is a pass of its own after the host's).
DEVICE_FRAMES = 50


@dataclass
class Settings:
    """How long each measurement runs: a time ``seconds`` or exactly ``frames`` calls."""

    seconds: float
    frames: int | None
    batch: int
    quick: bool = False
    max_frames: int = 2000


class _Rows:
    """Collects one engine's rows at one configuration."""

    def __init__(self, name: str, variant: str, config: BenchConfig, log: Callable[[str], None]):
        backend = get_backend(name)
        self.name, self.variant, self.config, self.log = name, variant, config, log
        self.kind = backend.kind
        self.common = dict(backend=name, variant=variant, family=backend.family, kind=backend.kind,
                           exact=bool(backend.exact), comparison=bool(backend.comparison), config=config.name)
        self.measurements: list[Measurement] = []
        self.steps: list[StepTiming] = []
        self.notes: list[str] = []
        self._search: str | None = None

    def search(self, stream=None) -> str:
        """The engine's search in words: ``stream``'s, or a stream's of the configuration opened once."""
        if stream is not None:
            self._search = stream.search_work()
        if self._search is None:
            stream = get_backend(self.name).open_stream(self.config.geometry, variant=self.variant)
            try:
                self._search = stream.search_work()
            finally:
                stream.close()
        return self._search

    def add(self, mode: str, batch: int, times: list[float], memory: tuple[dict, dict], rss: tuple[int, int],
            search: str, *, latencies: list[float] | None = None, **fields) -> Measurement:
        """A row from each call's seconds; ``latencies``, where a frame's result is not its call's, give p50/p99."""
        timing = Timing.of(times)
        m = Measurement.from_timing(
            timing, batch, **self.common, mode=mode, search=search,
            target_fps=row_target(self.config.name, mode, self.kind), memory_start=memory[0],
            memory_end=memory[1], rss_start=rss[0], rss_end=rss[1], **fields)
        if latencies:
            latency = Timing.of(latencies)
            m.p50_ms, m.p99_ms = latency.p50_ms, latency.p99_ms
        self.measurements.append(m)
        extra = f", {fields['preset']} preset, maps={fields['maps']}" if "preset" in fields else ""
        load = f", {fields['load']} core(s) busy" if fields.get("load") else ""
        self.log(f"  {self.name}/{self.variant} {self.config.name} {mode}{extra}{load}: {m.fps:.1f} fps "
                 f"(p50 {m.p50_ms:.3f} ms, p99 {m.p99_ms:.3f} ms, {m.frames_timed} calls)")
        return m


def _timed(call, s: Settings, before=lambda: None, *, minimum: int = 2) -> tuple[list[float], float]:
    # With a fixed number of calls, one untimed call warms up (it may compile or allocate).
    per_call = warm_up(call, 0.0 if s.frames is not None else s.seconds, before)
    count = frame_count(s.seconds, per_call, minimum=minimum, maximum=s.max_frames, fixed=s.frames)
    return time_calls(call, count, before), per_call


def _device_frame_ms(stream, feeder: FrameFeeder, clock, count: int) -> float:
    """Median device time of a frame: from a mark before its upload to one after its reduction."""
    spans = []
    with clock.active():
        for _ in range(count):
            frames = feeder.next()
            start = clock.mark()
            stream.upload(frames)
            stream.preprocess()
            stream.match()
            stream.reduce()
            end = clock.mark()
            stream.download(False)
            stream.advance()
            spans.append(clock.seconds(start, end))
    return statistics.median(spans) * 1e3


def _device_steps_ms(driver: StepDriver, clock, count: int) -> dict:
    spans = {step: [] for step in DEVICE_STEPS}
    with clock.active():
        for _ in range(count):
            driver.prepare()
            for step in STEPS:
                if step not in DEVICE_STEPS:
                    driver.step(step)
                    continue
                start = clock.mark()
                driver.enqueue(step)
                end = clock.mark()
                driver.stream.synchronize()
                spans[step].append(clock.seconds(start, end))
    return {step: statistics.median(v) * 1e3 for step, v in spans.items()}


def _on_device(rows: _Rows, measure: Callable, clock):
    """``measure()`` where the device has a clock of its own; a clock that fails is noted, the row kept."""
    if clock is None:
        return None
    try:
        return measure()
    except Exception as exc:  # the host clock's figures stand without the device's
        rows.notes.append(f"{rows.name}/{rows.variant} at {rows.config.name}: no device time "
                          f"({type(exc).__name__}: {exc})")
        return None


def _stream_modes(rows: _Rows, frames, s: Settings, batch: int) -> None:
    config, find = rows.config, find_obstacles_for(rows.config)
    stream, feeder = open_primed(rows.name, rows.variant, config, batch, frames=frames)
    try:
        search = rows.search(stream)
        memory_start = stream.memory()
        holder = {}

        def before():
            holder["frames"] = feeder.next()

        def whole():
            for out in stream.run(holder["frames"], maps=False):
                find(out)

        rss_start = rss_bytes()
        times, per_frame = _timed(whole, s, before)
        clock = device_clock(stream)
        device_ms = _on_device(rows, lambda: _device_frame_ms(stream, feeder, clock, min(len(times), DEVICE_FRAMES)),
                               clock)
        mode = "pipeline" if batch == 1 else f"batch {batch}"
        rows.add(mode, batch, times, (memory_start, stream.memory()), (rss_start, rss_bytes()), search,
                 device_ms=device_ms)

        if batch == 1:
            driver = StepDriver(stream, feeder, find)
            count = frame_count(s.seconds / 2, per_frame, minimum=1, maximum=s.max_frames, fixed=s.frames)
            per_step = {step: [] for step in STEPS}
            for _ in range(count):
                driver.prepare()
                for step in STEPS:
                    per_step[step] += time_calls(lambda: driver.step(step), 1)
            rows.steps.append(StepTiming(
                backend=rows.name, variant=rows.variant, config=config.name, frames_timed=count,
                median_ms={k: statistics.median(v) * 1e3 for k, v in per_step.items()},
                device_ms=_on_device(rows, lambda: _device_steps_ms(driver, clock, min(count, DEVICE_FRAMES)), clock)))

        if stream.resident_preload:
            sets = min(len(feeder.order), 8 if batch == 1 else 4)
            stream.preload(feeder.frame_sets(sets))
            resident_start = stream.memory()
            driver = StepDriver(stream, feeder, find, preloaded=sets)
            rss_start = rss_bytes()
            times, _ = _timed(driver.frame, s)
            rows.add("resident" if batch == 1 else f"resident batch {batch}", batch, times,
                     (resident_start, stream.memory()), (rss_start, rss_bytes()), search, frames="device (preloaded)")
        elif rows.kind == "gpu" and batch == 1:
            rows.notes.append(f"{rows.name}/{rows.variant}: frames cannot be kept resident on the device; "
                              f"its pipeline figures include the upload")
    finally:
        stream.close()


def _detector_mode(rows: _Rows, frames, s: Settings, setting: DetectorSetting, load: int) -> None:
    from ..detector import Detector

    preset, maps = setting.preset, setting.maps
    detector = Detector(backend=rows.name, variant=rows.variant, preset=preset, maps=maps,
                        **{k: getattr(rows.config, k) for k in ("block_size", "search_range", "scale")})
    feeder = FrameFeeder(frames)
    holder = {}

    def before():
        holder["frame"] = feeder.next()[0]

    if setting.pipelined:
        # One frame stays in flight: each call queues a frame and collects the one before.
        detector.submit(feeder.next()[0])

        def call():
            detector.submit(holder["frame"])
            detector.collect()
    else:
        if detector.process(feeder.next()[0]) is not None:
            raise RuntimeError(f"{rows.name}/{rows.variant}: the first frame of a detector must give no result")

        def call():
            detector.process(holder["frame"])

    with busy_cores(load):
        memory_start, rss_start = detector.memory(), rss_bytes()
        times, _ = _timed(call, s, before)
        memory_end, rss_end = detector.memory(), rss_bytes()
    latencies = None
    if setting.pipelined:
        while detector.pending:
            detector.collect()
        # A frame queued in one call comes out at the end of the next.
        latencies = [a + b for a, b in zip(times, times[1:])]
    rows.add("detector pipelined" if setting.pipelined else "detector", 1, times, (memory_start, memory_end),
             (rss_start, rss_end), rows.search(), latencies=latencies, preset=preset, maps=maps, load=load)
    detector.reset()


def measure_engine(name: str, variant: str, config: BenchConfig, frames, s: Settings,
                   log: Callable[[str], None]) -> _Rows:
    """Every mode of ``config`` for one engine; returns its rows, step times and notes."""
    rows = _Rows(name, variant, config, log)
    batches = [1, s.batch] if config.name == paper_config() and s.batch > 1 else [1]
    for batch in batches:
        _stream_modes(rows, frames, s, batch)
    for setting in config.detector:
        if s.quick and (not setting.maps or setting.pipelined):
            continue
        _detector_mode(rows, frames, s, setting, 0)
    if not s.quick:
        for load in config.busy_cores:
            for setting in config.detector:
                if setting.maps and not setting.pipelined:
                    _detector_mode(rows, frames, s, setting, load)
    return rows
