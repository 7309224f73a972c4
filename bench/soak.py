"""Soak: many frames through one detector per backend, and many detectors created and dropped; memory measured.

For each backend: one detector processes ``--frames`` frames (default
100,000) of a generated clip, cycled; then ``--detectors`` detectors (default
1,000) are each created, given two frames and dropped. Around each phase,
after a warm-up, this measures

* the host's resident memory (``/proc/self/statm``), native threads
  (``/proc/self/status``) and open file descriptors (``/proc/self/fd``);
* the device memory in use, from the driver where there is one to ask: for a
  CUDA device, ``cuMemGetInfo`` through Warp (``Device.free_memory``, the
  whole device) and, where ``nvidia-smi`` runs, this process's own use; for
  an OpenCL GPU of NVIDIA, ``nvidia-smi`` likewise (core OpenCL has no query
  of memory in use). A CPU device's memory is host memory: the resident size
  is its measure (Warp's CPU arrays and PoCL's buffers are allocated there).

A phase passes when nothing grows beyond the tolerances below between the
warm measurement and the end. Exit status 0 when every phase passes, 1
otherwise. Not part of the test run (a shortened run is: tests/test_soak.py).

Usage::

    python bench/soak.py                                  # 100,000 frames, 1,000 detectors, every kernel backend
    python bench/soak.py --frames 5000 --detectors 100    # a short pass
    python bench/soak.py --backends warp:cpu,opencl --json soak.json
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field

import bbme
from bbme.backends import get_backend
from bbme.synthetic import SyntheticClip

#: Growth allowed between the warm measurement and the end of a phase.
RSS_TOLERANCE = 16 * 2**20  # host resident memory: Python's and the drivers' allocators keep some slack
DEVICE_TOLERANCE = 4 * 2**20  # device memory read from the driver (nvidia-smi reports whole MiB)
THREAD_TOLERANCE = 0  # native threads: every stream's threads end with it
FD_TOLERANCE = 0  # open file descriptors

#: Frames the detectors cycle through, and frames given to each warm-up.
CLIP_FRAMES = 48
WARM_FRAMES = 200
WARM_DETECTORS = 20


def host_rss() -> int:
    """Resident set size of this process in bytes."""
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def native_threads() -> int:
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith("Threads:"):
                return int(line.split()[1])
    return threading.active_count()


def open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def nvidia_smi_process_memory() -> int | None:
    """Device memory this process holds on NVIDIA GPUs, by nvidia-smi, in bytes; ``None`` where it cannot say."""
    if shutil.which("nvidia-smi") is None:
        return None
    try:
        out = subprocess.run(["nvidia-smi", "--query-compute-apps=pid,used_memory", "--format=csv,noheader,nounits"],
                             capture_output=True, text=True, timeout=30, check=True).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    used = [int(mib) * 2**20 for pid, mib in (line.split(",") for line in out.splitlines() if "," in line)
            if int(pid) == os.getpid()]
    return sum(used) if used else None


class DeviceMemory:
    """Reads the memory in use on a backend's device from its driver, or says why it cannot."""

    def __init__(self, backend_name: str):
        backend = get_backend(backend_name)
        self.kind = backend.kind
        self.readers: dict[str, callable] = {}
        if backend.kind == "cpu":
            self.source = "host memory (the resident size)"
            return
        device = getattr(backend, "device", None)
        if backend.family == "warp" and device is not None:
            total = device.total_memory
            self.readers["cuMemGetInfo (whole device)"] = lambda: total - device.free_memory
        vendor = getattr(getattr(backend, "device", None), "vendor", "") if backend.family == "opencl" else "NVIDIA"
        if "NVIDIA" in str(vendor).upper() and nvidia_smi_process_memory() is not None:
            self.readers["nvidia-smi (this process)"] = nvidia_smi_process_memory
        self.source = ", ".join(self.readers) or "not readable: this driver has no query of the memory in use"

    def read(self) -> dict[str, int]:
        return {name: reader() for name, reader in self.readers.items()}


@dataclass
class Phase:
    """One soak phase's figures."""

    backend: str
    variant: str
    phase: str
    count: int
    seconds: float = 0.0
    rss_start: int = 0
    rss_end: int = 0
    rss_peak: int = 0
    threads_start: int = 0
    threads_end: int = 0
    fds_start: int = 0
    fds_end: int = 0
    device_source: str = ""
    device_start: dict = field(default_factory=dict)
    device_end: dict = field(default_factory=dict)
    problems: list = field(default_factory=list)

    def measure_start(self, memory: DeviceMemory) -> None:
        gc.collect()
        self.rss_start = self.rss_peak = host_rss()
        self.threads_start, self.fds_start = native_threads(), open_fds()
        self.device_source, self.device_start = memory.source, memory.read()

    def sample(self) -> None:
        self.rss_peak = max(self.rss_peak, host_rss())

    def measure_end(self, memory: DeviceMemory) -> None:
        gc.collect()
        time.sleep(0.2)  # threads of dropped streams finish exiting
        self.rss_end = host_rss()
        self.rss_peak = max(self.rss_peak, self.rss_end)
        self.threads_end, self.fds_end = native_threads(), open_fds()
        self.device_end = memory.read()
        growth = [("host resident memory", self.rss_end - self.rss_start, RSS_TOLERANCE),
                  ("native threads", self.threads_end - self.threads_start, THREAD_TOLERANCE),
                  ("open file descriptors", self.fds_end - self.fds_start, FD_TOLERANCE)]
        growth += [(f"device memory by {name}", self.device_end[name] - self.device_start[name], DEVICE_TOLERANCE)
                   for name in self.device_start]
        self.problems = [f"{what} grew by {amount} (tolerance {limit})" for what, amount, limit in growth
                         if amount > limit]


def soak_frames(backend: str, frames: int, clip: list, memory: DeviceMemory, *, sample_every: int = 1000) -> Phase:
    """``frames`` frames through one detector on ``backend``."""
    detector = bbme.Detector(backend=backend)
    for i in range(WARM_FRAMES):
        detector.process(clip[i % len(clip)])
    phase = Phase(backend, detector.variant, "frames", frames)
    phase.measure_start(memory)
    start = time.perf_counter()
    for i in range(frames):
        detector.process(clip[i % len(clip)])
        if i % sample_every == 0:
            phase.sample()
    phase.seconds = time.perf_counter() - start
    phase.measure_end(memory)
    return phase


def soak_detectors(backend: str, count: int, clip: list, memory: DeviceMemory) -> Phase:
    """``count`` detectors on ``backend``, each created, given two frames and dropped."""

    def one() -> str:
        detector = bbme.Detector(backend=backend)
        detector.process(clip[0])
        detector.process(clip[1])
        return detector.variant

    for _ in range(WARM_DETECTORS):
        variant = one()
    phase = Phase(backend, variant, "detectors", count)
    phase.measure_start(memory)
    start = time.perf_counter()
    for i in range(count):
        one()
        if i % 50 == 0:
            phase.sample()
    phase.seconds = time.perf_counter() - start
    phase.measure_end(memory)
    return phase


def kernel_backends() -> list[str]:
    """Every bit-exact kernel backend usable here, aliases left out."""
    return [name for name in bbme.backends()
            if get_backend(name).exact and get_backend(name).family != "numpy" and get_backend(name).name == name]


def parse_size(text: str) -> tuple[int, int]:
    width, _, height = text.partition("x")
    if not (width.isdigit() and height.isdigit()) or int(width) < 16 or int(height) < 16:
        raise argparse.ArgumentTypeError(f"--size must be WIDTHxHEIGHT, each >= 16, got {text!r}")
    return int(width), int(height)


def positive(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return int(text)


def run(*, backends: list[str], frames: int, detectors: int, size: tuple[int, int], log=print) -> list[Phase]:
    """Both phases for every backend, in order; returns their figures."""
    width, height = size
    clip = list(SyntheticClip(CLIP_FRAMES, height=height, width=width, seed=11))
    phases = []
    for backend in backends:
        memory = DeviceMemory(backend)
        for phase in (soak_frames(backend, frames, clip, memory), soak_detectors(backend, detectors, clip, memory)):
            phases.append(phase)
            log(describe(phase))
    return phases


def describe(phase: Phase) -> str:
    mib = 2**20
    rate = f", {phase.count / phase.seconds:.0f}/s" if phase.seconds > 0 else ""
    device = "; ".join(f"{name} {phase.device_start[name] / mib:.1f} -> {phase.device_end[name] / mib:.1f} MiB"
                       for name in phase.device_start) or phase.device_source
    verdict = "ok" if not phase.problems else "FAIL: " + "; ".join(phase.problems)
    return (f"{phase.backend} ({phase.variant}) {phase.count} {phase.phase} in {phase.seconds:.1f} s{rate}: "
            f"RSS {phase.rss_start / mib:.1f} -> {phase.rss_end / mib:.1f} MiB (peak {phase.rss_peak / mib:.1f}), "
            f"threads {phase.threads_start} -> {phase.threads_end}, fds {phase.fds_start} -> {phase.fds_end}; "
            f"device: {device}; {verdict}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=positive, default=100_000, help="frames through one detector (100000)")
    parser.add_argument("--detectors", type=positive, default=1000, help="detectors created and dropped (1000)")
    parser.add_argument("--backends", default=None,
                        help="comma-separated backend names (default: every kernel backend usable here)")
    parser.add_argument("--size", type=parse_size, default=(640, 480), metavar="WxH", help="frame size (640x480)")
    parser.add_argument("--json", metavar="FILE", help="write the figures as JSON")
    args = parser.parse_args(argv)
    backends = [b.strip() for b in args.backends.split(",")] if args.backends else kernel_backends()
    unknown = [b for b in backends if b not in bbme.backends()]
    if unknown:
        parser.error(f"--backends: {', '.join(unknown)} cannot run here (see 'bbme backends')")
    phases = run(backends=backends, frames=args.frames, detectors=args.detectors, size=args.size)
    if args.json:
        with open(args.json, "w") as out:
            json.dump({"command": " ".join(sys.argv), "bbme": bbme.__version__,
                       "tolerances": {"rss": RSS_TOLERANCE, "device": DEVICE_TOLERANCE, "threads": THREAD_TOLERANCE,
                                      "fds": FD_TOLERANCE},
                       "phases": [asdict(p) for p in phases]}, out, indent=1)
    failed = [p for p in phases if p.problems]
    print(f"soak: {len(phases) - len(failed)} of {len(phases)} phases within tolerance")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
