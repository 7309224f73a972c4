"""Frame paths on a GPU: device frames, host frames synchronous and pipelined, and the copy bandwidth.

    python bench/gpu_frames.py [--json FILE] [--seconds S] [--repeats N] [--quick]

Through the public API (``Detector.process``, ``Detector.pipelined``,
``BatchDetector``; preset ``paper``, ``maps=False``: frame in, obstacles out)
on every GPU backend here, for 1080p S16 R32 (scale 1) and 640x480 /2 S8 R16
(one stream, and 64 streams per call), each frame path named:

* ``host``: NumPy frames in pageable memory, ``process()`` (one frame at a time);
* ``host pipelined``: the same frames through ``pipelined()`` (one frame in flight);
* ``device``: frames already on the device (Warp CUDA arrays on Warp backends,
  pyopencl arrays on OpenCL), ``process()``;
* ``device pipelined``: the same through ``pipelined()``;
* ``pinned buffer`` and ``pinned buffer pipelined`` (Warp CUDA): each frame
  given as ``detector.frame_buffer()``, the pinned staging buffer, without
  writing it here (it stands for a camera or decoder filling it): the host
  copy is left out, what remains is the upload and the rest.

Each row gives frames/s (median of ``--repeats`` runs, with their spread) and
the per-frame latency p50 and p99 (frame in to obstacles out: for the
pipelined paths from ``submit`` of a frame to ``collect`` of its result).
Beside them: the pinned and pageable host-to-device bandwidth and the host
copy into pinned staging, measured here, and the frame rates they bound.
Prints a table last; ``--json`` writes everything.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import traceback

import numpy as np

import bbme
from bbme.backends import get_backend
from bbme.synthetic import SyntheticClip

CONFIGS = {
    "1080p S16 R32": dict(height=1080, width=1920, block_size=16, search_range=32, scale=1),
    "640x480 /2 S8 R16": dict(height=480, width=640, block_size=8, search_range=16, scale=2),
}
BATCH = 64
DISTINCT = 8  # distinct frames cycled through, so that no result is a repeat of the last


def gpu_engines() -> list[tuple[str, str]]:
    engines = []
    for name in bbme.backends():
        backend = get_backend(name)
        if backend.kind == "gpu" and backend.exact and backend.name == name:
            variants = bbme.variants(name)
            engines.append((name, variants[0]))
            if name.startswith("warp:") and "candidates" in variants and variants[0] != "candidates":
                engines.append((name, "candidates"))
    return engines


def frames_for(config: dict, count: int, batch: int | None = None) -> list[np.ndarray]:
    clip = list(SyntheticClip(count, height=config["height"], width=config["width"], seed=5, pan=3))
    if batch is None:
        return clip
    return [np.stack([clip[(i + s) % count] for s in range(batch)]) for i in range(count)]


def on_device(backend_name: str, frames: list[np.ndarray]) -> list:
    """The frames as device arrays this backend reads in place (host arrays where it reads none)."""
    backend = get_backend(backend_name)
    if backend.family == "warp" and backend.kind == "gpu":
        import warp as wp

        return [wp.array(f, dtype=wp.uint8, device=backend.device) for f in frames]
    if backend.family != "opencl":
        return frames
    import pyopencl as cl
    import pyopencl.array as cla

    queue = cl.CommandQueue(backend.context)
    arrays = [cla.to_device(queue, f) for f in frames]
    queue.finish()
    return arrays


def timed_run(detector, frames, *, pipelined: bool, seconds: float) -> tuple[float, list[float], int]:
    """Frames/s, per-frame latencies (s) and the frame count of one run of at least ``seconds``."""
    latencies: list[float] = []
    count = 0
    deadline = time.perf_counter() + seconds
    started = time.perf_counter()
    def frame():
        return detector.frame_buffer() if frames is None else frames[count % len(frames)]

    if not pipelined:
        while time.perf_counter() < deadline or count < 50:
            tick = time.perf_counter()
            detector.process(frame())
            latencies.append(time.perf_counter() - tick)
            count += 1
    else:
        submitted: list[float] = []

        def feed():
            nonlocal count
            while time.perf_counter() < deadline or count < 50:
                submitted.append(time.perf_counter())
                yield frame()
                count += 1

        for index, _ in enumerate(detector.pipelined(feed())):
            latencies.append(time.perf_counter() - submitted[index])
    elapsed = time.perf_counter() - started
    return count / elapsed, latencies, count


def measure(make_detector, frames, *, pipelined, seconds, repeats, warm_up) -> dict:
    """``frames`` None: each frame is the detector's frame_buffer() (see the module docstring)."""
    detector = make_detector()
    for frame in warm_up[:4]:  # open the stream (allocate, compile, capture) and warm up; runs continue it
        detector.process(frame)
    runs, latencies, total = [], [], 0
    for _ in range(repeats):
        fps, lat, count = timed_run(detector, frames, pipelined=pipelined, seconds=seconds)
        runs.append(fps)
        latencies.extend(lat)
        total += count
    lat_ms = np.array(latencies) * 1e3
    return {"fps": statistics.median(runs), "runs": runs, "spread": (min(runs), max(runs)),
            "p50_ms": float(np.percentile(lat_ms, 50)), "p99_ms": float(np.percentile(lat_ms, 99)),
            "frames": total, "backend": detector.backend, "variant": detector.variant}


def bandwidth(frame_bytes: int) -> dict:
    """Host-to-device copy rates (pinned, pageable) and the host copy into pinned staging, in GB/s."""
    import warp as wp

    from bbme.backends.warp.transfer import ParallelCopy

    device = next((d for d in wp.get_cuda_devices()), None)
    if device is None:
        return {"error": "no Warp CUDA device"}
    size = 64 * 2**20
    pinned = wp.zeros(size, dtype=wp.uint8, device="cpu", pinned=True)
    pageable = wp.array(np.ones(size, np.uint8), dtype=wp.uint8, device="cpu")
    target = wp.zeros(size, dtype=wp.uint8, device=device)

    def rate(destination, source) -> float:
        """GB/s of ten copies of ``size`` bytes, after one untimed."""
        wp.copy(destination, source)
        wp.synchronize_device(device)
        tick = time.perf_counter()
        for _ in range(10):
            wp.copy(destination, source)
        wp.synchronize_device(device)
        return 10 * size / (time.perf_counter() - tick) / 1e9

    out = {"bytes": size, "frame_bytes": frame_bytes, "h2d_pinned_GBps": rate(target, pinned),
           "h2d_pageable_GBps": rate(target, pageable), "d2h_pinned_GBps": rate(pinned, target)}
    copier = ParallelCopy()
    source, view = np.ones(frame_bytes, np.uint8).reshape(-1, 1920 * 3), pinned.numpy()[:frame_bytes].reshape(-1, 1920 * 3)
    copier.copy(view, source)
    tick = time.perf_counter()
    for _ in range(50):
        copier.copy(view, source)
    out["host_to_pinned_GBps"] = 50 * frame_bytes / (time.perf_counter() - tick) / 1e9
    out["host_copy_threads"] = copier.workers
    copier.close()
    for key in ("h2d_pinned_GBps", "h2d_pageable_GBps", "host_to_pinned_GBps"):
        out[key.replace("_GBps", "_bound_fps_1080p_bgr")] = out[key] * 1e9 / frame_bytes
    return out


def machine() -> dict:
    info = {"python": platform.python_version(), "numpy": np.__version__, "bbme": bbme.__version__,
            "backends": bbme.backends()}
    try:
        import warp as wp

        info["warp"] = wp.__version__
        info["gpus"] = [f"{d.alias}: {d.name}" for d in wp.get_cuda_devices()]
    except Exception as exc:  # noqa: BLE001 - recorded, not fatal
        info["warp"] = f"unavailable: {exc}"
    for name in bbme.backends():
        info.setdefault("descriptions", {})[name] = get_backend(name).description
    return info


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="write the measurements here")
    parser.add_argument("--seconds", type=float, default=1.0, help="length of one run (1.0)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per measurement; the median is reported (3)")
    parser.add_argument("--quick", action="store_true", help="one short run per measurement")
    parser.add_argument("--backends", help="comma-separated backend names (default: every GPU backend here), "
                                           "each with its default variant")
    args = parser.parse_args(argv)
    if args.quick:
        args.seconds, args.repeats = 0.3, 1
    engines = gpu_engines() if not args.backends else [(n, bbme.variants(n)[0]) for n in args.backends.split(",")]
    report = {"machine": machine(), "settings": {"seconds": args.seconds, "repeats": args.repeats,
                                                 "preset": "paper", "maps": False}, "rows": []}
    report["bandwidth"] = bandwidth(1920 * 1080 * 3) if any(e[0].startswith("warp:cuda") for e in engines) else {}
    if not engines:
        print("no GPU backend here:", bbme.unavailable(), file=sys.stderr)
    for config_name, config in CONFIGS.items():
        params = dict(block_size=config["block_size"], search_range=config["search_range"], scale=config["scale"])
        host = frames_for(config, DISTINCT)
        batches = frames_for(config, 4, BATCH) if config["scale"] == 2 else None
        for backend, variant in engines:
            device = on_device(backend, host)
            cases = [("host", host, False, None), ("host pipelined", host, True, None),
                     ("device", device, False, None), ("device pipelined", device, True, None)]
            if backend.startswith("warp:cuda"):
                cases += [("pinned buffer", None, False, None), ("pinned buffer pipelined", None, True, None)]
            if batches is not None:
                device_batches = on_device(backend, batches)
                cases += [(f"host, {BATCH} streams", batches, False, BATCH),
                          (f"host pipelined, {BATCH} streams", batches, True, BATCH),
                          (f"device, {BATCH} streams", device_batches, False, BATCH),
                          (f"device pipelined, {BATCH} streams", device_batches, True, BATCH)]
            for path, frames, pipelined, streams in cases:
                def make(streams=streams):
                    options = dict(backend=backend, variant=variant, preset="paper", maps=False, **params)
                    return bbme.BatchDetector(streams=streams, **options) if streams else bbme.Detector(**options)

                row = {"config": config_name, "backend": backend, "variant": variant, "path": path,
                       "streams": streams or 1}
                try:
                    row.update(measure(make, frames, pipelined=pipelined, seconds=args.seconds,
                                       repeats=args.repeats, warm_up=host if streams is None else batches))
                    row["frames_per_s"] = row["fps"] * (streams or 1)
                except Exception as exc:  # noqa: BLE001 - one failed row must not lose the others
                    row["error"] = f"{type(exc).__name__}: {exc}"
                    traceback.print_exc()
                report["rows"].append(row)
                print(json.dumps(row), flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as out:
            json.dump(report, out, indent=1)
    print_table(report)
    return 0


def print_table(report: dict) -> None:
    from tabulate import tabulate

    bw = report.get("bandwidth") or {}
    if "h2d_pinned_GBps" in bw:
        print(f"\npinned H2D {bw['h2d_pinned_GBps']:.1f} GB/s (1080p BGR bound {bw['h2d_pinned_bound_fps_1080p_bgr']:.0f} "
              f"fps), pageable H2D {bw['h2d_pageable_GBps']:.1f} GB/s ({bw['h2d_pageable_bound_fps_1080p_bgr']:.0f} fps), "
              f"host copy into pinned staging {bw['host_to_pinned_GBps']:.1f} GB/s with {bw['host_copy_threads']} "
              f"thread(s) ({bw['host_to_pinned_bound_fps_1080p_bgr']:.0f} fps), D2H pinned {bw['d2h_pinned_GBps']:.1f} GB/s")
    rows = []
    for r in report["rows"]:
        if "error" in r:
            rows.append([r["config"], r["backend"], r["variant"], r["path"], "error", "", "", r["error"][:60]])
            continue
        low, high = r["spread"]
        rows.append([r["config"], r["backend"], r["variant"], r["path"], f"{r['frames_per_s']:.0f}",
                     f"{r['p50_ms']:.3f}", f"{r['p99_ms']:.3f}", f"{low * r['streams']:.0f}-{high * r['streams']:.0f}"])
    print(tabulate(rows, headers=["config", "backend", "variant", "frame path", "frames/s", "p50 ms", "p99 ms",
                                  "spread"], tablefmt="github"))


if __name__ == "__main__":
    sys.exit(main())
