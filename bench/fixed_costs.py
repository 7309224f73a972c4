"""Where a paper-setting frame's time goes on an OpenCL CPU device: launches, waits, transfers, host stages.

``Detector.process`` on the ``cpu`` variant (PoCL) is taken apart into its
pieces, each timed on the host clock, and the same frame's commands on the
device's own clock (a profiling queue's events), for each preset with and
without the maps, in alternating rounds so that a shared machine's load
weighs on every setting alike::

    python bench/fixed_costs.py --rounds 5 --frames 300 [--presets paper,default]

Host pieces of a frame, in order (the detector's own code, called piece by piece):

* ``check``: the frame's validation (``check_frame``, the shape check);
* ``upload``: enqueueing the frame's copy to the device;
* ``launch``: enqueueing steps 1-4 (``frame_cpu``; a registering stream's
  rows, shift and search) and the reduction;
* ``read``: enqueueing the reads of the results (one, or two with the maps);
* ``wait``: ``finish()``, until the device has done all of it;
* ``unpack``: the results as :class:`~bbme.result.StepOutputs`;
* ``stages``: the preset's host stages (steps 9-15, ``HostStages`` itself),
  and split: ``confidence`` (step 10), ``fit`` (11), ``moving`` (12),
  ``changed`` (12b), ``obstacles`` (9 or 13), ``tracking`` (14),
  ``steering`` (15).

Device side (events of the profiling queue, microseconds): ``queued``, from
the upload's enqueue to its start; ``copy in``; ``frame`` (steps 1-4, from
the copy's end to a marker after the search: a registering stream's
launches and the gaps between them); ``reduce``; ``copy out``; and
``gaps``, the device's idle time around the reads. ``whole`` is
``Detector.process`` as a user calls it, timed in the same rounds.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import time

import numpy as np
import pyopencl as cl
from tabulate import tabulate

import bbme
from bbme import benchmark
from bbme.params import check_frame

HOST = ("check", "upload", "launch", "read", "wait", "unpack", "stages")
#: The host stages, split (``confidence`` to ``changed`` for presets with match confidence).
STAGES = ("confidence", "fit", "moving", "changed", "obstacles", "tracking", "steering")
DEVICE = ("queued", "copy in", "frame", "reduce", "copy out", "gaps")


def detector_for(backend: str, preset: str, maps: bool, config) -> bbme.Detector:
    return bbme.Detector(backend=backend, variant="cpu", preset=preset, maps=maps, block_size=config.block_size,
                         search_range=config.search_range, scale=config.scale)


def cpu_stream(detector: bbme.Detector):
    """The OpenCL stream inside the detector's one time-baseline slot (no fps: one) and its fault guard."""
    (guarded,) = detector._stream._streams
    return guarded._stream


def pieces(detector: bbme.Detector, frame: np.ndarray, stage_times: dict) -> tuple[dict, dict, tuple]:
    """One frame through the detector's steps, each timed; the stream's queue must be a profiling queue,
    and the host stages timed by :func:`timed_stages` into ``stage_times``. Returns the host times,
    the device events, and what the frame gave (its :class:`~bbme.result.StepOutputs` and the host
    stages' findings), which are ``Detector.process``'s own (``tests/test_fixed_costs.py``).

    The device commands are those of ``CpuStream.run`` for a primed frame, in its order: the frame's
    copy, steps 1-4 in one launch (a registering stream: the rows' launch, then the shift and the
    search, ``match()``), the reduction, the reads; markers after the steps and after the reduction
    carry the device's timestamps of each group.
    """
    clock = time.perf_counter
    stream = cpu_stream(detector)
    queue = stream.queue
    host, events = {}, {}
    t0 = clock()
    frame = check_frame(frame)
    geometry = detector._check_shape(frame.shape, "frame")
    t1 = clock()
    frames = frame[None]
    events["copy in"] = cl.enqueue_copy(queue, stream.frames_buffer, frames, is_blocking=False)
    t2 = clock()
    stream._whole_frame[stream._slot].enqueue(queue)
    if stream.registration is not None:
        stream.match()
    events["frame"] = cl.enqueue_marker(queue)
    stream.reduce()
    events["reduce"] = cl.enqueue_marker(queue)
    t3 = clock()
    reads = [cl.enqueue_copy(queue, stream._host["small"], stream.small, is_blocking=False)]
    if detector.maps or stream.confidence:
        reads.append(cl.enqueue_copy(queue, stream._host["maps"], stream.maps, is_blocking=False))
    t4 = clock()
    queue.finish()
    t5 = clock()
    outputs = stream._outputs(stream._host, detector.maps)
    stream.advance()
    detector._stream._frame += 1  # the bookkeeping of Detector.process, which these pieces stand for
    detector._index += 1
    detector._collected += 1
    stage_times.update(dict.fromkeys(STAGES, 0.0))
    t6 = clock()
    findings = detector._stages(outputs[0], 0)
    t7 = clock()
    host.update(check=t1 - t0, upload=t2 - t1, launch=t3 - t2, read=t4 - t3, wait=t5 - t4, unpack=t6 - t5,
                stages=t7 - t6, **stage_times)
    del geometry
    events["copy out"] = reads
    return host, events, (outputs[0], findings)


#: The functions of ``bbme.stages.frame`` that each host stage calls, timed in place (step numbers of
#: docs/ALGORITHM.md); what the stages do between them (the projection, the column extents) is in
#: ``stages`` only.
STAGE_FUNCTIONS = {"camera_still": "confidence", "confident_blocks": "confidence", "fit_background": "fit",
                   "moving_blocks": "moving", "changed_blocks": "changed", "moving_regions": "obstacles"}


@contextlib.contextmanager
def timed_stages(detector: bbme.Detector):
    """Time the host stages as ``HostStages.__call__`` runs them: its own code, with a clock around
    each stage function it calls (the module's names, the trackers' and filters' ``update``)."""
    from bbme import reference
    from bbme.stages import frame as host_stages

    clock = time.perf_counter
    times = dict.fromkeys(STAGES, 0.0)

    def timed(function, stage):
        def call(*args, **kwargs):
            start = clock()
            try:
                return function(*args, **kwargs)
            finally:
                times[stage] += clock() - start
        return call

    stages = detector._stages
    patched = [(host_stages, name, stage) for name, stage in STAGE_FUNCTIONS.items()]
    patched.append((reference, "find_obstacles", "obstacles"))
    patched += [(tracker, "update", "tracking") for tracker in stages._trackers or ()]
    patched += [(steering, "update", "steering") for steering in stages._filters]
    originals = [getattr(owner, name) for owner, name, _ in patched]
    for (owner, name, stage), function in zip(patched, originals):
        setattr(owner, name, timed(function, stage))
    try:
        yield times
    finally:
        for (owner, name, _), function in zip(patched, originals):
            if name == "update":
                delattr(owner, name)  # the instance's attribute; the class's method shows again
            else:
                setattr(owner, name, function)


def device_times(events: dict) -> dict:
    copy_in, frame_done, reduce_done = events["copy in"], events["frame"].profile.end, events["reduce"].profile.end
    reads = [(e.profile.start, e.profile.end) for e in events["copy out"]]
    copy_out = sum(end - start for start, end in reads)
    out = {"queued": copy_in.profile.start - copy_in.profile.queued,
           "copy in": copy_in.profile.end - copy_in.profile.start,
           "frame": frame_done - copy_in.profile.end, "reduce": reduce_done - frame_done,
           "copy out": copy_out, "gaps": reads[-1][1] - reduce_done - copy_out}
    return {k: v / 1e3 for k, v in out.items()}


def measure(backend: str, config, preset: str, maps: bool, frames: np.ndarray, count: int) -> dict:
    feeder = benchmark.FrameFeeder(frames)
    detector = detector_for(backend, preset, maps, config)
    detector.process(feeder.next()[0])
    stream = cpu_stream(detector)
    host = {k: [] for k in HOST + STAGES}
    device = {k: [] for k in DEVICE}
    whole = []
    with stream.profiled(), timed_stages(detector) as stage_times:
        for _ in range(count):
            host_times, events, _ = pieces(detector, feeder.next()[0], stage_times)
            for k, v in host_times.items():
                host[k].append(v * 1e6)
            for k, v in device_times(events).items():
                device[k].append(v)
    for _ in range(count):
        frame = feeder.next()[0]
        start = time.perf_counter()
        detector.process(frame)
        whole.append((time.perf_counter() - start) * 1e6)
    detector.reset()
    row = {"preset": preset, "maps": maps}
    row.update({f"{k} us": statistics.median(v) for k, v in host.items()})
    row["sum us"] = sum(row[f"{k} us"] for k in HOST)
    row.update({f"dev {k} us": statistics.median(v) for k, v in device.items()})
    row["whole us"] = statistics.median(whole)
    row["whole fps"] = 1e6 / row["whole us"]
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default="opencl:0:0")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--frames", type=int, default=300, help="frames per setting and round")
    parser.add_argument("--presets", default="paper,default",
                        help="comma-separated presets, settings allowed (default: paper,default); "
                             "e.g. default,default:fit_balance=0 for an A/B of one setting")
    args = parser.parse_args(argv)
    config = benchmark.CONFIGS[benchmark.PAPER]
    frames = benchmark.bench_frames(config)
    settings = [(p, m) for p in args.presets.split(",") for m in (False, True)]
    rounds = {s: [] for s in settings}
    load = [os.getloadavg()]
    for _ in range(args.rounds):
        for preset, maps in settings:
            rounds[(preset, maps)].append(measure(args.backend, config, preset, maps, frames, args.frames))
    load.append(os.getloadavg())
    table = []
    for setting, rows in rounds.items():
        merged = {"preset": setting[0], "maps": setting[1]}
        for key in rows[0]:
            if key.endswith("us") or key.endswith("fps"):
                merged[key] = statistics.median(r[key] for r in rows)
        table.append(merged)
    print(f"{args.backend}, {config.label}; median over {args.rounds} rounds of "
          f"{args.frames} frames; load average {[round(x, 2) for x in load[0]]} -> {[round(x, 2) for x in load[1]]}")
    print(tabulate(table, headers="keys", floatfmt=".1f", tablefmt="github"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
