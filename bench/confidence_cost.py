"""What the match-confidence outputs cost: paper streams against confidence streams, interleaved.

For every backend and kernel variant it opens two streams at one benchmark
configuration, a paper stream and a confidence stream (``confidence=True``:
steps 4b and 4c, ``second`` and ``texture``, downloaded every frame), and
times the whole pipeline (``Stream.run(frames, maps=False)``) and the match
step alone (synchronized) of each in alternating rounds, so that the load of
a shared machine weighs on both alike. Prints the median of each and the
ratio, and the pipeline's CPU time a frame (every thread of the process, the
device's included on a CPU device: less sensitive to other processes than
the wall clock)::

    python bench/confidence_cost.py --backends opencl:0:0 --variants cpu --rounds 7
"""

from __future__ import annotations

import argparse
import statistics
import time

from tabulate import tabulate

from bbme import benchmark
from bbme.backends import get_backend


def open_primed(name: str, variant: str, config: benchmark.BenchConfig, *, confidence: bool):
    stream = get_backend(name).open_stream(config.geometry, variant=variant, confidence=confidence)
    feeder = benchmark.FrameFeeder(benchmark.bench_frames(config))
    stream.run(feeder.next(), maps=False)
    return stream, feeder


def time_pipeline(stream, feeder, frames: int) -> tuple[list[float], float]:
    """Seconds of each of ``frames`` whole frames, and the process's CPU seconds a frame over them."""
    times = []
    cpu = time.process_time()
    for _ in range(frames):
        batch = feeder.next()
        start = time.perf_counter()
        stream.run(batch, maps=False)
        times.append(time.perf_counter() - start)
    return times, (time.process_time() - cpu) / frames


def time_match(stream, feeder, frames: int) -> list[float]:
    """Seconds of the match step alone (the device synchronized before and after), ``frames`` times."""
    times = []
    for _ in range(frames):
        stream.upload(feeder.next())
        stream.preprocess()
        stream.synchronize()
        start = time.perf_counter()
        stream.match()
        stream.synchronize()
        times.append(time.perf_counter() - start)
        stream.reduce()
        stream.download(False)
        stream.advance()
    return times


def measure(name: str, variant: str, config: benchmark.BenchConfig, *, rounds: int, frames: int) -> dict:
    streams = {kind: open_primed(name, variant, config, confidence=kind == "confidence")
               for kind in ("paper", "confidence")}
    pipeline = {kind: [] for kind in streams}
    cpu = {kind: [] for kind in streams}
    match = {kind: [] for kind in streams}
    try:
        for stream, feeder in streams.values():  # warm up, untimed
            time_pipeline(stream, feeder, max(2, frames // 10))
        for _ in range(rounds):
            for kind, (stream, feeder) in streams.items():
                times, cpu_per_frame = time_pipeline(stream, feeder, frames)
                pipeline[kind] += times
                cpu[kind].append(cpu_per_frame)
                match[kind] += time_match(stream, feeder, max(1, frames // 4))
    finally:
        for stream, _ in streams.values():
            stream.close()
    row = {"engine": f"{name}/{variant}"}
    for kind in streams:
        row[f"{kind} ms"] = statistics.median(pipeline[kind]) * 1e3
        row[f"{kind} match ms"] = statistics.median(match[kind]) * 1e3
        row[f"{kind} cpu ms"] = statistics.median(cpu[kind]) * 1e3
    row["pipeline x"] = row["confidence ms"] / row["paper ms"]
    row["match x"] = row["confidence match ms"] / row["paper match ms"]
    row["cpu x"] = row["confidence cpu ms"] / row["paper cpu ms"]
    row["confidence fps"] = 1e3 / row["confidence ms"]
    return row


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="paper", choices=list(benchmark.CONFIGS))
    parser.add_argument("--backends", default=None, help="comma-separated backend names (default: every one)")
    parser.add_argument("--variants", default=None, help="comma-separated variants (default: all)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds per engine (default 5)")
    parser.add_argument("--frames", type=int, default=200, help="frames per round (default 200)")
    args = parser.parse_args(argv)
    _, engines = benchmark.select_engines(args.backends, args.variants)
    config = benchmark.CONFIGS[args.config]
    rows = []
    for name, variant in engines:
        backend = get_backend(name)
        if not backend.exact or backend.comparison or backend.family == benchmark.REFERENCE_FAMILY:
            continue
        rows.append(measure(name, variant, config, rounds=args.rounds, frames=args.frames))
        print(tabulate([rows[-1]], headers="keys", floatfmt=".3f"), flush=True)
    print()
    print(tabulate(rows, headers="keys", floatfmt=".3f", tablefmt="github"))


if __name__ == "__main__":
    main()
