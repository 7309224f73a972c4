"""The ``opencl`` backend family: the pipeline as OpenCL C kernels, on any OpenCL device.

Backend names are ``opencl:P:D`` (platform P, device D, as OpenCL enumerates
them) and the alias ``opencl``, which opens the first GPU, or the first CPU
device when there is no GPU. PyOpenCL is imported only when this family is
probed or opened.

Kernel variants (see ``VARIANTS``), each bit-exact with :mod:`bbme.reference`:

``naive``
    one work-item per block, every candidate straight from global memory.
``tiled``
    one work-group per tile of a block row, staging the current rows and the
    previous frame's search strip in local memory (the GPU default).
``cpu``
    SIMD-shaped for CPU devices such as PoCL: 16 candidates per vector
    (the CPU default).
``pruned``
    exact successive elimination: a candidate whose bound
    ``|sum(block) - sum(candidate)|`` cannot beat the best so far is skipped.

Every variant also serves confidence streams (``confidence=True``: the
runner-up cost and the texture of docs/ALGORITHM.md steps 4b and 4c), in the
same pass as its search and bit-exact too; each kernel's comment says why.
Their code is compiled for confidence streams only (``CONFIDENCE``).
"""

from __future__ import annotations

import re

from ..base import Backend, BackendUnavailableError

__all__ = ["OpenCLBackend"]

INSTALL_HINT = "pip install pyopencl pocl-binary-distribution"
_NAME = re.compile(r"opencl:(\d+):(\d+)")


def _import_pyopencl():
    try:
        import pyopencl
    except ImportError as exc:
        raise BackendUnavailableError(f"pyopencl cannot be imported ({exc}); {INSTALL_HINT}") from exc
    return pyopencl


def _platforms(cl):
    """OpenCL platforms; an ICD loader that finds none raises or returns an empty list."""
    try:
        return cl.get_platforms()
    except cl.Error as exc:
        # ICD loaders report "no platform" as an error: CL_PLATFORM_NOT_FOUND_KHR (-1001).
        if "PLATFORM_NOT_FOUND" in str(exc) or "-1001" in str(exc):
            return []
        raise


def _platform_devices(cl, platform):
    try:
        return platform.get_devices()
    except cl.Error:  # a platform with no usable device (CL_DEVICE_NOT_FOUND)
        return []


def _is_gpu(cl, device) -> bool:
    return bool(device.type & cl.device_type.GPU)


#: Why each device that cannot compile OpenCL C cannot (``None``: it can), by device handle: checked once.
_COMPILE_FAULTS: dict[int, str | None] = {}


def _compile_fault(cl, device) -> str | None:
    """Why ``device``'s OpenCL compiler fails on a one-line kernel, or ``None`` where it builds.

    A driver may list a device that it cannot compile for: PoCL's wheel links
    an LLVM that does not know CPUs newer than itself (it asks LLVM for the
    host CPU's name, gets ``generic``, and every build fails with "unknown
    target CPU 'generic'"). Such a device is left out, with the compiler's
    words as the reason, rather than failing the first frame.
    """
    key = device.int_ptr
    if key not in _COMPILE_FAULTS:
        try:
            cl.Program(cl.Context([device]), "__kernel void probe(__global int *a) { a[0] = 1; }").build()
            _COMPILE_FAULTS[key] = None
        except (cl.Error, RuntimeError) as exc:
            log = " ".join(line.strip() for line in str(exc).splitlines() if "error" in line.lower())
            _COMPILE_FAULTS[key] = (
                f"its OpenCL compiler cannot build a one-line kernel ({log or exc}); where the driver's "
                "compiler does not know this CPU, a newer PoCL (for example Debian's pocl-opencl-icd) runs here")
    return _COMPILE_FAULTS[key]


def _enumerate(cl, faults: dict[str, str] | None = None):
    """Every device that compiles, as ``(name, platform, device)``: GPUs first, then the others, each in
    OpenCL order. The names keep OpenCL's indices; a device left out gets its reason in ``faults``."""
    found = []
    for p, platform in enumerate(_platforms(cl)):
        for d, device in enumerate(_platform_devices(cl, platform)):
            fault = _compile_fault(cl, device)
            if fault is None:
                found.append((f"opencl:{p}:{d}", platform, device))
            elif faults is not None:
                faults[f"opencl:{p}:{d}"] = fault
    found.sort(key=lambda item: not _is_gpu(cl, item[2]))  # stable: OpenCL order within a kind
    return found


def _no_platform_reason() -> str:
    return (
        "no OpenCL platform found: install an OpenCL driver (ICD) for the GPU, or the "
        f"portable CPU driver with `{INSTALL_HINT}`"
    )


class OpenCLBackend(Backend):
    """One OpenCL device, with its own context; streams get their own in-order queues.

    Parameters
    ----------
    name : str
        ``opencl:P:D``.
    device : pyopencl.Device
    platform : pyopencl.Platform
    """

    family = "opencl"
    VARIANTS = {
        "naive": "bbme.backends.opencl.naive:NaiveStream",
        "tiled": "bbme.backends.opencl.tiled:TiledStream",
        "cpu": "bbme.backends.opencl.cpu:CpuStream",
        "pruned": "bbme.backends.opencl.pruned:PrunedStream",
    }
    #: Default variant per kind of device: on CPUs the fastest measured (PoCL), on GPUs the
    #: local-memory tiles.
    DEFAULT_VARIANT = {"gpu": "tiled", "cpu": "cpu"}

    _opened: dict[str, "OpenCLBackend"] = {}

    def __init__(self, name: str, *, device, platform):
        cl = _import_pyopencl()
        kind = "gpu" if _is_gpu(cl, device) else "cpu"
        device_type = next((label for label, bit in (("GPU", cl.device_type.GPU), ("CPU", cl.device_type.CPU),
                                                     ("accelerator", cl.device_type.ACCELERATOR))
                            if device.type & bit), "device")
        description = (
            f"OpenCL {device_type} {device.name.strip()} ({device.max_compute_units} compute units) "
            f"on platform {platform.name.strip()} ({' '.join(platform.version.split()[:4])})"
        )
        super().__init__(name, kind=kind, description=description)
        self.device = device
        self.platform = platform
        self.context = cl.Context([device])

    @property
    def default_variant(self) -> str:
        return self.DEFAULT_VARIANT[self.kind]

    def accept_frames(self, frames, name, *, batch=None):
        """Host frames, and ``pyopencl.array.Array`` frames of this backend's context (``backend.context``)."""
        if frames.location == "host":
            return frames
        if frames.location != "opencl":
            raise TypeError(self.refusal(frames, name, "reads host frames and pyopencl arrays of its own context "
                                                       "(OpenCL cannot read CUDA arrays)"))
        if frames.source.context.int_ptr != self.context.int_ptr:
            raise ValueError(f"{name} is {frames.describe()} of another OpenCL context; backend {self.name!r} reads "
                             f"pyopencl arrays of its own context: bbme.backends.get_backend({self.name!r}).context")
        return frames

    @classmethod
    def probe(cls):
        try:
            cl = _import_pyopencl()
        except BackendUnavailableError as exc:
            return [], {"opencl": str(exc)}
        reasons = {}
        devices = _enumerate(cl, reasons)
        if not devices:
            return [], {**reasons, "opencl": _no_platform_reason() if not reasons else
                        "no OpenCL device here can compile (see the opencl:P:D reasons)"}
        names = [name for name, _, _ in devices]
        if not any(_is_gpu(cl, device) for _, _, device in devices):
            platforms = sorted({platform.name.strip() for _, platform, _ in devices})
            reasons["opencl:gpu"] = (
                f"no OpenCL GPU device found (platforms {platforms} offer only CPU devices); "
                "a GPU needs its vendor's OpenCL driver (ICD)"
            )
        # The alias last: it repeats a device already listed.
        return names + ["opencl"], reasons

    @classmethod
    def open(cls, name):
        if not isinstance(name, str):
            raise TypeError(f"backend must be a string, got {type(name).__name__} {name!r}")
        wanted = None
        if name != "opencl":
            match = _NAME.fullmatch(name)
            if match is None:
                raise ValueError(
                    "an OpenCL backend name must be 'opencl' or 'opencl:P:D' with P the platform "
                    f"and D the device index (see `bbme backends`), got {name!r}"
                )
            wanted = f"opencl:{int(match.group(1))}:{int(match.group(2))}"
        cl = _import_pyopencl()
        faults = {}
        devices = _enumerate(cl, faults)
        if wanted in faults:
            raise BackendUnavailableError(f"backend {name!r} cannot run: {faults[wanted]}")
        if not devices:
            why = "; ".join(f"{n}: {f}" for n, f in faults.items()) or _no_platform_reason()
            raise BackendUnavailableError(f"backend {name!r} cannot run: {why}")
        if wanted is None:
            wanted = devices[0][0]
        for concrete, platform, device in devices:
            if concrete == wanted:
                break
        else:
            raise BackendUnavailableError(
                f"backend {name!r} does not exist here; OpenCL devices found: "
                + ", ".join(f"{n} ({d.name.strip()})" for n, _, d in devices)
            )
        # One backend (one context) per device, whatever name opened it.
        if concrete not in cls._opened:
            cls._opened[concrete] = cls(concrete, device=device, platform=platform)
        return cls._opened[concrete]
