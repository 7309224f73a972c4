"""The ``warp`` backend family: NVIDIA Warp kernels on CUDA GPUs (``warp:cuda:N``) and the CPU (``warp:cpu``).

Warp is imported only when a ``warp`` backend is probed or opened. Each
variant is a stream class in its own module, listed in
:attr:`WarpBackend.VARIANTS`; some run on one kind of device only. Every
variant also serves confidence streams (``confidence=True``: docs/ALGORITHM.md
steps 4b and 4c), bit-exact, with kernels of their own that only confidence
streams compile.
"""

from __future__ import annotations

import os
import platform
import re
import sys
import tempfile
from contextlib import contextmanager

from ..base import Backend, BackendUnavailableError

__all__ = ["WarpBackend"]

INSTALL_HINT = "pip install warp-lang"
_NAME = re.compile(r"warp(?::(?:(cpu)|cuda:(0|[1-9][0-9]*)))?")


# Printed by Warp's native library straight to the stderr file descriptor on a
# machine without a GPU driver; probe() reports the same as the reason instead.
_NO_DRIVER_NOTICE = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver"


@contextmanager
def _without_native_line(text: str):
    """Hold back lines containing ``text`` that native code writes to fd 2; pass every other line on."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, AttributeError, ValueError):
        yield
        return
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            yield
        finally:
            try:
                sys.stderr.flush()
            except (OSError, ValueError):
                pass
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            kept = [line for line in held.read().decode(errors="replace").splitlines(True) if text not in line]
            if kept:
                sys.stderr.write("".join(kept))
                sys.stderr.flush()


def _warp():
    """Import and initialise Warp once, without its start-up banner."""
    import warp as wp

    wp.config.quiet = True  # older Warp releases
    if hasattr(wp, "LOG_WARNING"):
        wp.config.log_level = wp.LOG_WARNING
    with _without_native_line(_NO_DRIVER_NOTICE):
        wp.init()
    return wp


def _cuda_reason(wp) -> str:
    """Why Warp sees no CUDA device, in words."""
    runtime = getattr(getattr(getattr(wp, "_src", None), "context", None), "runtime", None)
    if runtime is not None:
        if not getattr(runtime, "is_cuda_enabled", True):
            return "this Warp build has no CUDA support; install a CUDA build of warp-lang"
        driver = getattr(runtime, "driver_version", ())
        if driver is None:
            return "the NVIDIA CUDA driver was not found or failed to initialise (no GPU, or no driver installed)"
        minimum = getattr(runtime, "min_driver_version", None)
        if driver and minimum and driver < minimum:
            return (f"the CUDA driver {driver[0]}.{driver[1]} is older than the {minimum[0]}.{minimum[1]} "
                    f"this Warp build needs; update the NVIDIA driver")
    return "the CUDA driver found no CUDA device"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


class WarpBackend(Backend):
    """One Warp device. ``device`` is the ``warp.Device``."""

    family = "warp"
    #: Every variant; :meth:`variants` lists those the device runs (``graph`` replays
    #: CUDA graphs on a GPU and Warp's recorded launches on the CPU, of the search
    #: ``GraphStream.SEARCH`` names for the device: ``candidates`` on a GPU).
    VARIANTS = {
        "graph": "bbme.backends.warp.graph:GraphStream",
        "split": "bbme.backends.warp.split:SplitStream",
        "pruned": "bbme.backends.warp.pruned:PrunedStream",
        "tiled": "bbme.backends.warp.tiled:TiledStream",
        "candidates": "bbme.backends.warp.candidates:CandidatesStream",
        "naive": "bbme.backends.warp.naive:NaiveStream",
    }
    #: Variants only the CPU runs (``split`` parallelises host-side launches).
    CPU_ONLY = frozenset({"split"})
    #: The default variant per kind of device: the fastest there. On the CPU the
    #: pruned search on every core; on a GPU, where a frame's kernels take
    #: microseconds, one graph launch instead of five launches, its search the
    #: ``candidates`` one (a thread per few candidates of a block, not per block).
    DEFAULTS = {"gpu": "graph", "cpu": "split"}

    def __init__(self, name: str, *, kind: str, description: str, device):
        super().__init__(name, kind=kind, description=description)
        self.device = device

    @classmethod
    def probe(cls):
        try:
            wp = _warp()
        except ImportError as exc:
            reason = f"Warp is not installed ({exc}); {INSTALL_HINT}"
            return [], {"warp:cuda:N": reason, "warp:cpu": reason}
        names = [f"warp:{d.alias}" for d in wp.get_cuda_devices()]
        unavailable = {}
        if not names:
            unavailable["warp:cuda:N"] = _cuda_reason(wp)
        if wp.is_cpu_available():
            names.append("warp:cpu")
        else:
            unavailable["warp:cpu"] = (
                "this Warp installation lacks its CPU compiler (warp/bin/warp-clang); "
                f"reinstall the full build: {INSTALL_HINT}"
            )
        return names, unavailable

    @classmethod
    def open(cls, name: str) -> "WarpBackend":
        if not isinstance(name, str):
            raise TypeError(f"backend must be a string, got {type(name).__name__} {name!r}")
        match = _NAME.fullmatch(name)
        if match is None:
            raise ValueError(f"backend must be 'warp', 'warp:cpu' or 'warp:cuda:N' (N a device number), got {name!r}")
        names, unavailable = cls.probe()
        if name == "warp":
            if not names:
                raise BackendUnavailableError(
                    "no Warp device can run here: " + "; ".join(f"{k}: {v}" for k, v in unavailable.items()))
            name = names[0]
            match = _NAME.fullmatch(name)
        if name not in names:
            if match.group(1):
                reason = unavailable.get("warp:cpu", "Warp reports no CPU device")
            else:
                cuda = [n for n in names if n.startswith("warp:cuda:")]
                reason = (f"this machine has {len(cuda)} CUDA device(s): {', '.join(cuda)}" if cuda
                          else unavailable.get("warp:cuda:N", "no CUDA device"))
            raise BackendUnavailableError(f"backend {name!r} is unavailable: {reason}")
        import warp as wp

        device = wp.get_device(name.split(":", 1)[1])
        if device.is_cuda:
            memory = getattr(device, "total_memory", 0) / 2**30
            description = (f"{device.name} ({device.alias}, sm_{device.arch}, {memory:.0f} GiB), "
                           f"Warp {wp.__version__}")
            kind = "gpu"
        else:
            description = f"CPU: {_cpu_model()}, {os.cpu_count()} logical cores, Warp {wp.__version__} (LLVM)"
            kind = "cpu"
        return cls(name, kind=kind, description=description, device=device)

    def accept_frames(self, frames, name, *, batch=None):
        """Host frames, and on a CUDA device CUDA arrays of that device (:mod:`bbme.backends.warp.cuda_frames`)."""
        if frames.location == "host":
            return frames
        if frames.location != "cuda" or not self.device.is_cuda:
            reads = "reads host frames and CUDA arrays of its device" if self.device.is_cuda else \
                "runs on the CPU and reads frames from host memory only"
            raise TypeError(self.refusal(frames, name, reads))
        from .cuda_frames import accept_cuda_frames

        return accept_cuda_frames(self, frames, name, batch=batch)

    def variants(self) -> list[str]:
        if self.kind == "gpu":
            return [v for v in self.VARIANTS if v not in self.CPU_ONLY]
        return list(self.VARIANTS)

    @property
    def default_variant(self) -> str:
        return self.DEFAULTS[self.kind]

    def resolve_variant(self, variant: str | None) -> str:
        variant = super().resolve_variant(variant)
        if variant not in self.variants():
            raise ValueError(
                f"variant must be one of {self.variants()} for backend {self.name!r}, got {variant!r} "
                f"(it runs on the CPU only)"
            )
        return variant

    def open_stream(self, geometry, *, variant=None, batch=1, **options):
        """Open a stream holding the device's lock: it allocates, compiles and (``graph``) captures."""
        from .device_lock import device_lock

        with device_lock(self.device):
            return super().open_stream(geometry, variant=variant, batch=batch, **options)
