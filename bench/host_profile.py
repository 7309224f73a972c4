"""Where a frame's host time goes: ``Detector.process`` under cProfile, per frame path.

    python bench/host_profile.py [--backend NAME] [--variant V] [--config paper|1080p] [--preset P]
                                 [--path host|device|pinned] [--frames N] [--top K] [--out FILE]

On a GPU the whole detector is host-bound (``bench/NOTES.md``): the device
finishes a paper-setting frame in about 0.1 ms and the call takes three
times that. This runs ``--frames`` frames through the public API after a
warm-up (the stream opened, its kernels compiled and its graphs captured),
first unprofiled, for the mean time a frame, then under cProfile, and
prints the functions that take the most time of their own (``tottime``),
and the same time summed per module, so that the Python of a call (Warp's
or PyOpenCL's enqueues, the copies, bbme's own stages) can be told from the
wait for the device (``synchronize_event``, ``finish``). The profiler's own
cost inflates calls that are cheap and many; read shares, not totals.

Frame paths: ``host`` NumPy frames; ``device`` the same frames as device
arrays the backend reads in place (Warp CUDA arrays, pyopencl arrays);
``pinned`` (Warp CUDA) each frame given as ``detector.frame_buffer()``.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import sys
import time
from collections import defaultdict

import bbme

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from gpu_frames import on_device  # noqa: E402 - the same device arrays as the frame-path bench

from bbme.synthetic import SyntheticClip  # noqa: E402

CONFIGS = {
    "paper": dict(height=480, width=640, block_size=8, search_range=16, scale=2),
    "1080p": dict(height=1080, width=1920, block_size=16, search_range=32, scale=1),
}


def run(detector, frames, count: int) -> float:
    """Seconds a frame over ``count`` frames (``frames`` None: the detector's pinned buffer)."""
    tick = time.perf_counter()
    for i in range(count):
        detector.process(detector.frame_buffer() if frames is None else frames[i % len(frames)])
    return (time.perf_counter() - tick) / count


def by_module(stats: pstats.Stats) -> list[tuple[str, float, int]]:
    """(module, own seconds, calls) summed over each source file, largest first."""
    totals: dict[str, list] = defaultdict(lambda: [0.0, 0])
    for (filename, _line, _name), (_cc, calls, own, _cum, _callers) in stats.stats.items():
        key = filename.split("site-packages/")[-1].split("/bbme/")[-1] if "/" in filename else "(built-in functions)"
        totals[key][0] += own
        totals[key][1] += calls
    return sorted(((k, v[0], v[1]) for k, v in totals.items()), key=lambda r: -r[1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", default=None, help="backend name (default: bbme's default)")
    parser.add_argument("--variant", default=None)
    parser.add_argument("--config", choices=sorted(CONFIGS), default="paper")
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--maps", action="store_true", help="return the maps (default off, as gpu_frames.py)")
    parser.add_argument("--path", choices=["host", "device", "pinned"], default="host")
    parser.add_argument("--frames", type=int, default=2000)
    parser.add_argument("--top", type=int, default=25)
    parser.add_argument("--out", help="also write the report here")
    args = parser.parse_args(argv)

    config = CONFIGS[args.config]
    params = {k: config[k] for k in ("block_size", "search_range", "scale")}
    detector = bbme.Detector(backend=args.backend, variant=args.variant, preset=args.preset, maps=args.maps, **params)
    host = list(SyntheticClip(8, height=config["height"], width=config["width"], seed=5, pan=3))
    for frame in host[:4]:
        detector.process(frame)  # open, compile, capture
    frames = {"host": host, "device": None, "pinned": None}[args.path]
    if args.path == "device":
        frames = on_device(detector.backend, host)
    if args.path == "pinned" and not detector.backend.startswith("warp:cuda"):
        raise SystemExit(f"--path pinned needs a Warp CUDA backend (a pinned staging buffer), got {detector.backend}")

    run(detector, frames, min(200, args.frames))
    plain = run(detector, frames, args.frames)
    profiler = cProfile.Profile()
    profiler.enable()
    profiled = run(detector, frames, args.frames)
    profiler.disable()

    out = io.StringIO()
    out.write(f"{detector.backend} / {detector.variant}, config {args.config}, preset {args.preset}, "
              f"maps {args.maps}, path {args.path}, {args.frames} frames\n")
    out.write(f"unprofiled {plain * 1e6:.1f} us a frame ({1 / plain:,.0f} fps); "
              f"profiled {profiled * 1e6:.1f} us\n\nown time per module (us a frame, calls a frame):\n")
    stats = pstats.Stats(profiler)
    for module, own, calls in by_module(stats)[:args.top]:
        out.write(f"  {own / args.frames * 1e6:8.1f}  {calls / args.frames:6.1f}  {module}\n")
    out.write("\n")
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(args.top)
    text = out.getvalue()
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as handle:
            handle.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
