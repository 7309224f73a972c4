"""How ``bbme batch`` scales: frames per second for 1, 2 and all workers, or 1, 2 and all GPUs.

What runs is data, in ``bench/fleet.json``: the generated recordings (count,
length, size), the detector, the worker counts and the repeats. ::

    python bench/fleet.py cpu            # local engine, 1, 2 and all CPU workers
    python bench/fleet.py gpu            # local engine over 1, 2 and all GPUs, and MultiDeviceBatch
    python bench/fleet.py cpu --json r.json --markdown r.md

Each figure is the whole run's frames (results) divided by the wall time of
``run_batch`` into a fresh batch folder: worker start-up, decoding, detection
and writing included, as a user sees it. The recordings are written once,
before any timing, as MJPG .avi files (decoding them is part of the work).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

import bbme
from bbme.devices import usable_cores, visible_gpus
from bbme.fleet import run_batch
from bbme.synthetic import SyntheticClip

HERE = Path(__file__).resolve().parent


def write_recordings(folder: Path, spec: dict) -> list[Path]:
    paths = []
    for i in range(spec["count"]):
        path = folder / f"drive{i:02d}.avi"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), spec["fps"],
                                 (spec["width"], spec["height"]))
        for frame in SyntheticClip(spec["frames"], height=spec["height"], width=spec["width"], seed=i):
            writer.write(frame)
        writer.release()
        paths.append(path)
    return paths


def machine() -> dict:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {"python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__,
                "bbme": bbme.__version__}
    for module in ("warp", "pyopencl", "ray"):
        try:
            versions[module] = __import__(module).__version__
        except Exception:  # not installed, or no driver: the figures say what ran
            pass
    return {"cpu": model, "logical_cores": os.cpu_count(), "usable_cores": usable_cores(),
            "gpus": visible_gpus(), "versions": versions}


def timed_run(paths, folder: Path, **options) -> dict:
    start = time.perf_counter()
    report = run_batch(paths, folder, **options)
    elapsed = time.perf_counter() - start
    if report.failed:
        raise SystemExit(f"a benchmark run failed: {report.failed}")
    frames = sum(r["results"] for r in report.rows)
    return {"frames": frames, "seconds": elapsed, "fps": frames / elapsed,
            "workers": [{k: w[k] for k in ("worker", "results", "fps", "detector_fps")} for w in report.workers]}


def measure(label: str, paths, scratch: Path, repeats: int, **options) -> dict:
    runs = []
    for r in range(repeats):
        runs.append(timed_run(paths, scratch / f"{label}-{r}", **options))
        print(f"{label} run {r + 1}: {runs[-1]['fps']:.0f} fps", file=sys.stderr, flush=True)
    fps = [run["fps"] for run in runs]
    return {"label": label, "options": {k: v for k, v in options.items() if k != "preset"},
            "fps_median": statistics.median(fps), "fps_runs": fps, "runs": runs}


def count_of(value, total: int) -> int:
    return total if value == "all" else int(value)


def cpu_rows(config: dict, paths, scratch: Path) -> list[dict]:
    detector = config["detector"]
    rows = []
    for value in config["cpu"]["workers"]:
        workers = count_of(value, usable_cores())
        rows.append(measure(f"cpu-{value}", paths, scratch, config["cpu"]["repeats"], workers=workers,
                            backend=detector["backend"], preset=detector["preset"]))
    return rows


def gpu_rows(config: dict, paths, scratch: Path) -> list[dict]:
    gpus = visible_gpus()
    if not gpus:
        raise SystemExit("no GPU is visible here (bbme.devices.visible_gpus() is empty)")
    rows = []
    for value in config["gpu"]["gpus"]:
        chosen = gpus[:count_of(value, len(gpus))]
        for per_gpu in config["gpu"]["workers_per_gpu"]:
            rows.append(measure(f"gpus-{len(chosen)}x{per_gpu}", paths, scratch, config["gpu"]["repeats"],
                                devices=chosen, workers=len(chosen) * per_gpu,
                                preset=config["detector"]["preset"]))
    return rows + multidevice_rows(config, gpus)


def multidevice_rows(config: dict, gpus: list[str]) -> list[dict]:
    spec = config["multidevice"]
    clip = list(SyntheticClip(spec["frames"], height=spec["height"], width=spec["width"], seed=0))
    rows = []
    for value in config["gpu"]["gpus"]:
        chosen = gpus[:count_of(value, len(gpus))]
        streams = spec["streams_per_gpu"] * len(chosen)
        batches = [np.stack([np.roll(f, 3 * s, axis=1) for s in range(streams)]) for f in clip]
        fps = []
        for _ in range(spec["repeats"]):
            with bbme.MultiDeviceBatch(streams=streams, devices=chosen, preset=config["detector"]["preset"],
                                       maps=False) as many:
                many.process(batches[0])
                many.process(batches[1])
                start = time.perf_counter()
                for batch in batches[2:]:
                    many.process(batch)
                fps.append(streams * (len(batches) - 2) / (time.perf_counter() - start))
        rows.append({"label": f"multidevice-{len(chosen)}", "devices": chosen, "streams": streams,
                     "fps_median": statistics.median(fps), "fps_runs": fps})
        print(f"MultiDeviceBatch on {len(chosen)} GPU(s): {statistics.median(fps):.0f} fps", file=sys.stderr)
    return rows


def markdown(result: dict) -> str:
    m = result["machine"]
    lines = [f"# bbme batch throughput ({result['mode']})", "",
             f"{m['cpu']}, {m['usable_cores']} usable of {m['logical_cores']} logical cores; GPUs: "
             f"{', '.join(m['gpus']) or 'none'}; " + ", ".join(f"{k} {v}" for k, v in m["versions"].items()), "",
             f"Recordings: {result['config']['recordings']}; detector: {result['config']['detector']}.", "",
             "| run | fps (median) | runs | scaling vs the first row |", "| --- | --: | --- | --: |"]
    base = result["rows"][0]["fps_median"]
    for row in result["rows"]:
        runs = ", ".join(f"{v:.0f}" for v in row["fps_runs"])
        lines.append(f"| {row['label']} | {row['fps_median']:.0f} | {runs} | {row['fps_median'] / base:.2f}x |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=["cpu", "gpu"])
    parser.add_argument("--config", default=str(HERE / "fleet.json"))
    parser.add_argument("--json", metavar="FILE")
    parser.add_argument("--markdown", metavar="FILE")
    args = parser.parse_args(argv)
    config = json.loads(Path(args.config).read_text())
    with tempfile.TemporaryDirectory(prefix="bbme-fleet-bench-") as scratch:
        scratch = Path(scratch)
        (scratch / "in").mkdir()
        paths = write_recordings(scratch / "in", config["recordings"])
        rows = (cpu_rows if args.mode == "cpu" else gpu_rows)(config, paths, scratch)
    result = {"mode": args.mode, "date": time.strftime("%Y-%m-%d"), "machine": machine(), "config": config,
              "rows": rows}
    text = markdown(result)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1) + "\n")
    if args.markdown:
        Path(args.markdown).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
