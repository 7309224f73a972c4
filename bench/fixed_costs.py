"""Where a paper-setting frame's time goes on an OpenCL CPU device: launches, waits, transfers, host stages.

``Detector.process`` on the ``cpu`` variant (PoCL) is taken apart into its
pieces, each timed on the host clock, and the same frame's commands on the
device's own clock (a profiling queue's events), for each preset with and
without the maps, in alternating rounds so that a shared machine's load
weighs on every setting alike::

    python bench/fixed_costs.py --rounds 5 --frames 300

Host pieces of a frame, in order (the detector's own code, called piece by piece):

* ``check``: the frame's validation (``check_frame``, the shape check);
* ``upload``: enqueueing the frame's copy to the device;
* ``launch``: enqueueing steps 1-4 (``frame_cpu``) and the reduction;
* ``read``: enqueueing the reads of the results (one, or two with the maps);
* ``wait``: ``finish()``, until the device has done all of it;
* ``unpack``: the results as :class:`~bbme.result.StepOutputs`;
* ``stages``: the preset's host stages (steps 9-15), and split: ``confidence``
  (step 10), ``fit`` (11), ``moving`` (12), ``obstacles`` (9 or 13),
  ``tracking`` (14), ``steering`` (15).

Device side (events of the profiling queue, microseconds): ``queued``, from
the upload's enqueue to its start; ``copy in``; ``frame`` (steps 1-4);
``reduce``; ``copy out``; and ``gaps``, the device's idle time between its
commands. ``whole`` is ``Detector.process`` as a user calls it, timed in the
same rounds.
"""

from __future__ import annotations

import argparse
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
#: The host stages, split (``confidence``, ``fit`` and ``moving`` for presets with match confidence).
STAGES = ("confidence", "fit", "moving", "obstacles", "tracking", "steering")
DEVICE = ("queued", "copy in", "frame", "reduce", "copy out", "gaps")


def _detector(backend: str, preset: str, maps: bool, config) -> bbme.Detector:
    return bbme.Detector(backend=backend, variant="cpu", preset=preset, maps=maps, block_size=config.block_size,
                         search_range=config.search_range, scale=config.scale)


def _cpu_stream(detector: bbme.Detector):
    """The OpenCL stream inside the detector's one time-baseline slot (no fps: one) and its fault guard."""
    (guarded,) = detector._stream._streams
    return guarded._stream


def _pieces(detector: bbme.Detector, frame: np.ndarray) -> tuple[dict, dict]:
    """One frame through the detector's steps, each timed; the stream's queue must be a profiling queue."""
    clock = time.perf_counter
    stream = _cpu_stream(detector)
    queue = stream.queue
    host, events = {}, {}
    t0 = clock()
    frame = check_frame(frame)
    geometry = detector._check_shape(frame.shape, "frame")
    t1 = clock()
    frames = frame[None]
    events["copy in"] = cl.enqueue_copy(queue, stream.frames_buffer, frames, is_blocking=False)
    t2 = clock()
    whole = stream._whole_frame[stream._slot]
    events["frame"] = cl.enqueue_nd_range_kernel(queue, whole.kernel, whole.global_size, whole.local_size)
    (reduce_launch,) = stream._reduce
    events["reduce"] = cl.enqueue_nd_range_kernel(queue, reduce_launch.kernel, reduce_launch.global_size,
                                                  reduce_launch.local_size)
    t3 = clock()
    reads = [cl.enqueue_copy(queue, stream._host["small"], stream.small, is_blocking=False)]
    if detector.maps or stream.confidence:
        reads.append(cl.enqueue_copy(queue, stream._host["maps"], stream.maps, is_blocking=False))
    t4 = clock()
    queue.finish()
    t5 = clock()
    outputs = _unpack(stream, detector.maps)
    stream.advance()
    detector._stream._frame += 1  # the bookkeeping of Detector.process, which these pieces stand for
    detector._index += 1
    detector._collected += 1
    t6 = clock()
    stages = _stage_times(detector, outputs[0])
    t7 = clock()
    host.update(check=t1 - t0, upload=t2 - t1, launch=t3 - t2, read=t4 - t3, wait=t5 - t4, unpack=t6 - t5,
                stages=t7 - t6, **stages)
    del geometry
    events["copy out"] = reads
    return host, events


def _stage_times(detector: bbme.Detector, out) -> dict:
    """The preset's host stages (``HostStages.__call__``, step by step), each timed, and the Result."""
    from bbme import reference
    from bbme.stages.confidence import confident_blocks
    from bbme.stages.egomotion import fit_background
    from bbme.stages.moving import moving_blocks
    from bbme.stages.regions import moving_regions

    clock = time.perf_counter
    stages, p, g = detector._stages, detector.preset, detector._geometry
    times = dict.fromkeys(STAGES, 0.0)
    t = clock()
    if p.confidence:
        valid = confident_blocks(out.motion, out.cost, out.second, out.texture, geometry=g, uniqueness=p.uniqueness,
                                 distinctness=p.distinctness, min_texture=p.min_texture)
        times["confidence"], t = clock() - t, clock()
        model = fit_background(out.motion, valid, min_blocks=p.min_fit_blocks, spread_floor=p.spread_floor,
                               max_terms=p.fit_terms)
        times["fit"], t = clock() - t, clock()
        mask = moving_blocks(out.motion, valid, model, geometry=g, spreads=p.spreads, min_residual=p.min_residual)
        mask.sum(axis=0).astype(np.int32)  # the Result's projection and column extents, as the detector makes them
        reference.column_extents(mask)
        times["moving"], t = clock() - t, clock()
        detections = moving_regions(mask, block_size=g.block_size, scale=g.scale, min_blocks=p.min_region_blocks,
                                    bridge=p.region_bridge)
    else:
        detections = reference.find_obstacles(out.projection, out.column_top, out.column_bottom,
                                               block_size=g.block_size, scale=g.scale,
                                               min_column_blocks=detector.params.min_column_blocks)
    times["obstacles"], t = clock() - t, clock()
    tracks, obstacles = None, detections
    if stages._trackers is not None:
        tracks = stages._trackers[0].update(detections)
        obstacles = sorted((k.box for k in tracks if k.confirmed), key=lambda o: (-o.area, o.x0))
    times["tracking"], t = clock() - t, clock()
    stages._filters[0].update(obstacles, tracks or [], g.width)
    times["steering"] = clock() - t
    return times


def _unpack(stream, maps: bool):
    """The unpacking half of ``OpenCLStream.download`` (the reads are already done)."""
    from bbme.result import StepOutputs

    g = stream.geometry
    bins, w = g.bins, g.grid_width
    record = stream._host["small"][0]
    out = StepOutputs(histogram=record[:bins].copy(), threshold=int(record[bins]),
                      projection=record[bins + 1:bins + 1 + w].copy(),
                      column_top=record[bins + 1 + w:bins + 1 + 2 * w].copy(),
                      column_bottom=record[bins + 1 + 2 * w:bins + 1 + 3 * w].copy())
    planes = dict(zip(stream.planes, stream._host["maps"][0]))
    if maps or stream.confidence:
        out.motion, out.cost = planes["motion"].copy(), planes["cost"].copy()
    if maps:
        out.mask, out.motion_image = planes["mask"].astype(bool), planes["motion_image"].astype(np.uint8)
    if stream.confidence:
        out.second, out.texture = planes["second"].copy(), planes["texture"].copy()
    return [out]


def _device_times(events: dict) -> dict:
    copy_out = events["copy out"]
    order = [events["copy in"], events["frame"], events["reduce"], *copy_out]
    spans = [(e.profile.start, e.profile.end) for e in order]
    busy = sum(end - start for start, end in spans)
    out = {"copy in": spans[0][1] - spans[0][0], "frame": spans[1][1] - spans[1][0],
           "reduce": spans[2][1] - spans[2][0], "copy out": sum(end - start for start, end in spans[3:]),
           "gaps": (spans[-1][1] - spans[0][0]) - busy,
           "queued": spans[0][0] - events["copy in"].profile.queued}
    return {k: v / 1e3 for k, v in out.items()}


def measure(backend: str, config, preset: str, maps: bool, frames: np.ndarray, count: int) -> dict:
    feeder = benchmark.FrameFeeder(frames)
    detector = _detector(backend, preset, maps, config)
    detector.process(feeder.next()[0])
    stream = _cpu_stream(detector)
    host = {k: [] for k in HOST + STAGES}
    device = {k: [] for k in DEVICE}
    whole = []
    with stream.profiled():
        for _ in range(count):
            pieces, events = _pieces(detector, feeder.next()[0])
            for k, v in pieces.items():
                host[k].append(v * 1e6)
            for k, v in _device_times(events).items():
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
    args = parser.parse_args(argv)
    config = benchmark.CONFIGS[benchmark.PAPER]
    frames = benchmark.bench_frames(config)
    settings = [(p, m) for p in ("paper", "default") for m in (False, True)]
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
