"""Benchmarks of the whole pipeline and of each step alone, per backend, variant and configuration.

Not part of the default test run: ``pytest bench`` (options in ``conftest.py``).
"""

from __future__ import annotations

import pytest

from bbme import benchmark as runner
from bbme.backends import get_backend


def _report(benchmark_fixture, *, engine, config, mode, batch, target, memory_start, memory_end):
    stats = benchmark_fixture.stats
    if stats is None:  # --benchmark-disable: nothing was timed
        return
    median = stats.stats.median
    fps = batch / median
    met = fps >= target
    benchmark_fixture.extra_info.update(
        backend=engine[0], variant=engine[1], config=config.name, config_label=config.label, mode=mode,
        batch=batch, fps=round(fps, 2), ms_per_frame=round(median * 1e3 / batch, 4), target_fps=target,
        target_met=met, memory_start=memory_start, memory_end=memory_end,
    )
    print(f"\n{engine[0]}/{engine[1]} {config.name} {mode}: {fps:.1f} fps, target {target:.0f} fps "
          f"{'met' if met else 'NOT met'}; memory {memory_end}")
    assert memory_end == memory_start, f"memory changed over the stream: {memory_start} -> {memory_end}"


def _pipeline(benchmark_fixture, engine, config, seconds, batch, resident):
    name, variant = engine
    stream, feeder = runner.open_primed(name, variant, config, batch)
    find = runner.find_obstacles_for(config)
    try:
        if resident:
            if not stream.resident_preload:
                pytest.skip(f"{name}/{variant} cannot keep frames resident on its device")
            sets = min(len(feeder.order), 8 if batch == 1 else 4)
            stream.preload(feeder.frame_sets(sets))
        driver = runner.StepDriver(stream, feeder, find, preloaded=sets if resident else 0)
        holder = {}

        def setup():
            holder["frames"] = feeder.next()

        def frame():
            for out in stream.run(holder["frames"], maps=False):
                find(out)

        run, before = (driver.frame, lambda: None) if resident else (frame, setup)
        rounds = runner.frames_to_time(run, seconds, minimum=3, before=before)
        memory_start = stream.memory()
        benchmark_fixture.pedantic(run, setup=None if resident else setup, rounds=rounds, iterations=1)
        mode = ("resident" if resident else "pipeline") if batch == 1 else \
            (f"resident batch {batch}" if resident else f"batch {batch}")
        _report(benchmark_fixture, engine=engine, config=config, mode=mode, batch=batch,
                target=runner.target_fps(config.name, mode, get_backend(name).kind),
                memory_start=memory_start, memory_end=stream.memory())
    finally:
        stream.close()


def test_pipeline(benchmark, engine, bench_config, bench_seconds):
    """Whole frames, one stream: upload to obstacles."""
    _pipeline(benchmark, engine, bench_config, bench_seconds, 1, resident=False)


def test_resident(benchmark, engine, bench_config, bench_seconds):
    """Whole frames already in device memory (streams that can keep them there)."""
    _pipeline(benchmark, engine, bench_config, bench_seconds, 1, resident=True)


def test_batched(benchmark, engine, bench_config, bench_seconds, bench_batch):
    """``--bbme-batch`` streams per call at the paper setting; fps counts every stream's frames."""
    _pipeline(benchmark, engine, bench_config, bench_seconds, bench_batch, resident=False)


def test_step(benchmark, engine, bench_config, bench_seconds, step):
    """One step alone; the steps before it run untimed in the set-up, those after in the tear-down."""
    name, variant = engine
    stream, feeder = runner.open_primed(name, variant, bench_config)
    try:
        driver = runner.StepDriver(stream, feeder, runner.find_obstacles_for(bench_config))
        index = runner.STEPS.index(step)

        def setup():
            driver.prepare()
            for earlier in runner.STEPS[:index]:
                driver.step(earlier)

        def teardown(_step):
            for later in runner.STEPS[index + 1:]:
                driver.step(later)

        rounds = runner.frames_to_time(driver.frame, bench_seconds, minimum=3)
        memory_start = stream.memory()
        benchmark.pedantic(driver.step, args=(step,), setup=setup, teardown=teardown, rounds=rounds)
        stats = benchmark.stats
        if stats is not None:
            benchmark.extra_info.update(backend=name, variant=variant, config=bench_config.name, step=step,
                                        ms=round(stats.stats.median * 1e3, 4))
            print(f"\n{name}/{variant} {bench_config.name} {step}: {stats.stats.median * 1e3:.3f} ms")
        assert stream.memory() == memory_start
    finally:
        stream.close()


@pytest.mark.parametrize("preset", ["paper", "default"])
def test_detector(benchmark, engine, bench_config, bench_seconds, preset):
    """``Detector(preset=...).process(frame)``, the whole public pipeline with the preset's host stages."""
    import bbme

    name, variant = engine
    detector = bbme.Detector(backend=name, variant=variant, preset=preset, block_size=bench_config.block_size,
                             search_range=bench_config.search_range, scale=bench_config.scale)
    feeder = runner.FrameFeeder(runner.bench_frames(bench_config))
    detector.process(feeder.next()[0])
    holder = {}

    def setup():
        holder["frame"] = feeder.next()[0]

    def frame():
        detector.process(holder["frame"])

    rounds = runner.frames_to_time(frame, bench_seconds, minimum=3, before=setup)
    memory_start = detector.memory()
    benchmark.pedantic(frame, setup=setup, rounds=rounds, iterations=1)
    _report(benchmark, engine=engine, config=bench_config, mode=f"detector {preset}", batch=1,
            target=runner.target_fps(bench_config.name, "detector", get_backend(name).kind),
            memory_start=memory_start, memory_end=detector.memory())
