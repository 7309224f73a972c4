"""The machine record of a run: CPU, cores, load, GPUs, versions, and the measured copy bandwidth."""

from __future__ import annotations

import os
import platform
import subprocess
import time
from importlib import metadata
from typing import Callable, Iterable

import numpy as np

from .. import __version__
from ..backends import get_backend

__all__ = ["machine_info", "thread_settings", "versions", "source_revision", "load_average", "rss_bytes",
           "copy_bandwidth"]


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages: other work on the machine skews every figure."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


#: Environment variables that set how many threads a backend's runtime uses: a figure means
#: little without them (PoCL's pthread device, OpenMP and the BLAS libraries under NumPy, OpenCV).
THREAD_VARIABLES = ("POCL_MAX_PTHREAD_COUNT", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "OPENCV_FOR_THREADS_NUM")


def thread_settings() -> dict[str, str]:
    """The :data:`THREAD_VARIABLES` set in this process's environment, by name."""
    return {name: os.environ[name] for name in THREAD_VARIABLES if name in os.environ}


def machine_info(backend_names: Iterable[str] = ()) -> dict:
    """CPU model and cores, the load average now, the GPUs named by the backends' descriptions, and the
    OpenCL CPU devices (their platform's version says which PoCL ran: the wheel's or the system's)."""
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    gpus, opencl_cpus = [], []
    for name in backend_names:
        try:
            backend = get_backend(name)
        except Exception:
            continue
        if backend.kind == "gpu":
            gpus.append(f"{name}: {backend.description}")
        elif backend.family == "opencl":
            opencl_cpus.append(f"{name}: {backend.description}")
    info = {"cpu": _cpu_model(), "logical_cores": os.cpu_count(), "usable_cores": usable,
            "platform": platform.platform(), "gpus": gpus, "opencl_cpus": opencl_cpus,
            "load_average_start": load_average(), "thread_settings": thread_settings()}
    try:
        import cv2

        info["opencv_threads"] = cv2.getNumThreads()
    except ImportError:
        pass
    return info


def versions() -> dict:
    """Versions of Python and the packages the backends run on (None where not installed)."""
    out = {"python": platform.python_version(), "bbme": __version__, "source": source_revision()}
    for key, dist in (("numpy", "numpy"), ("opencv", "opencv-python-headless"), ("warp", "warp-lang"),
                      ("pyopencl", "pyopencl"), ("pocl", "pocl-binary-distribution"),
                      ("pytest-benchmark", "pytest-benchmark")):
        try:
            out[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[key] = None
    if out["opencv"] is None:
        try:
            import cv2

            out["opencv"] = cv2.__version__
        except ImportError:
            pass
    return out


def source_revision() -> str | None:
    """The git commit of the source tree being measured, with ``+dirty`` for uncommitted changes."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=here, capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
                               cwd=os.path.dirname(here), capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "") if commit else None


def rss_bytes() -> int:
    """The process's resident set size, bytes (0 where /proc is missing)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


# -- copy bandwidth ---------------------------------------------------------------------------------
def _median_rate(copy: Callable[[], float], nbytes: int, repeats: int) -> float:
    copy()  # the first copy may map or pin pages
    return nbytes / float(np.median([copy() for _ in range(repeats)]))


def _warp_copies(backend, nbytes: int, repeats: int) -> dict:
    import warp as wp

    device = backend.device
    target = wp.empty(nbytes, dtype=wp.uint8, device=device)
    pinned = wp.zeros(nbytes, dtype=wp.uint8, device="cpu", pinned=True)
    pageable = wp.zeros(nbytes, dtype=wp.uint8, device="cpu", pinned=False)
    stream = wp.get_stream(device)

    def timed(source):
        def copy() -> float:
            start = stream.record_event(wp.Event(device, enable_timing=True))
            wp.copy(target, source)
            end = stream.record_event(wp.Event(device, enable_timing=True))
            return wp.get_event_elapsed_time(start, end, synchronize=True) / 1e3
        return copy

    return {"pinned_h2d_bytes_s": _median_rate(timed(pinned), nbytes, repeats),
            "pageable_h2d_bytes_s": _median_rate(timed(pageable), nbytes, repeats)}


def _opencl_copies(backend, nbytes: int, repeats: int) -> dict:
    import pyopencl as cl

    queue = cl.CommandQueue(backend.context, backend.device)
    target = cl.Buffer(backend.context, cl.mem_flags.READ_WRITE, size=nbytes)
    host = np.zeros(nbytes, np.uint8)

    def copy() -> float:
        start = time.perf_counter()
        cl.enqueue_copy(queue, target, host, is_blocking=True)
        return time.perf_counter() - start

    return {"pageable_h2d_bytes_s": _median_rate(copy, nbytes, repeats)}


#: backend family -> how to measure host-to-device copies on one of its GPUs.
COPY_PROBES: dict[str, Callable] = {"warp": _warp_copies, "opencl": _opencl_copies}


def copy_bandwidth(backend_names: Iterable[str], *, nbytes: int = 1920 * 1080 * 3, repeats: int = 20) -> dict:
    """Measured host-to-device bandwidth (bytes/s) of each GPU backend, copies of ``nbytes`` (a 1080p BGR frame).

    Warp: from pinned and from pageable host memory, timed with CUDA events;
    OpenCL: a blocking write from a NumPy array, on the host clock.
    """
    out = {}
    for name in backend_names:
        backend = get_backend(name)
        probe = COPY_PROBES.get(backend.family)
        if backend.kind != "gpu" or probe is None:
            continue
        try:
            out[name] = {"bytes": nbytes, **probe(backend, nbytes, repeats)}
        except Exception as exc:  # a figure that cannot be taken is said so, not guessed
            out[name] = {"bytes": nbytes, "error": f"{type(exc).__name__}: {exc}"}
    return out
