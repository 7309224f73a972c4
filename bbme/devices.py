"""Which devices the workers of a batch, or the streams of a :class:`bbme.MultiDeviceBatch`, run on.

Devices are backend names from the registry (:func:`bbme.backends`):
``warp:cuda:N`` and ``opencl:P:D`` GPUs, or a CPU backend. GPUs are counted
as the drivers enumerate them, so ``CUDA_VISIBLE_DEVICES`` limits them as
it limits any CUDA program. A GPU is counted once, in one family: the first
of ``bbme.backends.AUTO_PREFERENCE["gpu"]`` (Warp, then OpenCL) that sees
any, so that ``warp:cuda:0`` and the OpenCL name of the same card never
both get workers.

Every function takes the device list as ``available`` (a list of
:class:`Device`), by default what the registry finds here, so the
assignment logic is the same with the fake lists of the tests.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .backends import AUTO_PREFERENCE, FAMILIES, backends, get_backend, resolve
from .params import check_int

__all__ = ["Device", "registry_devices", "visible_gpus", "usable_cores", "worker_devices", "assign_streams",
           "stream_devices"]


@dataclass(frozen=True)
class Device:
    """One backend device: its name, ``"cpu"`` or ``"gpu"``, and its family (``warp``, ``opencl``...)."""

    name: str
    kind: str
    family: str


def registry_devices() -> list[Device]:
    """The bit-exact devices usable here, aliases left out (``opencl`` repeats ``opencl:P:D``)."""
    found = []
    for name in backends():
        backend = get_backend(name)
        if backend.exact and backend.name == name:
            found.append(Device(name, backend.kind, backend.family))
    return found


def visible_gpus(family: str | None = None, *, available: list[Device] | None = None) -> list[str]:
    """The GPU device names, of ``family`` or else of the first family that sees any (see the module)."""
    available = registry_devices() if available is None else available
    families = [family] if family is not None else list(AUTO_PREFERENCE["gpu"])
    for name in families:
        gpus = [d.name for d in available if d.kind == "gpu" and d.family == name]
        if gpus:
            return gpus
    return []


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity, which container limits narrow), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not on Linux
        return max(1, os.cpu_count() or 1)


def _fastest_cpu(available: list[Device]) -> str:
    """The CPU device ``backend="auto"`` takes (``AUTO_PREFERENCE["cpu"]``), else the reference."""
    for family in AUTO_PREFERENCE["cpu"]:
        for device in available:
            if device.kind == "cpu" and device.family == family:
                return device.name
    return "numpy"


def _check_devices(devices, available: list[Device]) -> list[str]:
    if isinstance(devices, str) or not hasattr(devices, "__iter__"):
        raise TypeError(f"devices must be a list of backend names, got {type(devices).__name__} {devices!r}")
    devices = list(devices)
    if not devices:
        raise ValueError("devices must name at least one backend, got none")
    known = {d.name for d in available}
    for name in devices:
        if not isinstance(name, str):
            raise TypeError(f"devices must hold backend names, got {type(name).__name__} {name!r}")
        if name not in known:
            raise ValueError(f"devices: {name!r} is not a device usable here; usable: {sorted(known)}")
    return devices


def worker_devices(backend: str = "auto", *, workers: int | None = None, devices=None,
                   available: list[Device] | None = None) -> tuple[list[str], str | None]:
    """The device of every worker of a batch.

    Parameters
    ----------
    backend : str
        ``"auto"``: every visible GPU, else the fastest CPU backend; a family
        (``"warp"``, ``"opencl"``): its GPUs, else its CPU device; a device
        name (``"warp:cuda:1"``, ``"numpy"``): that device.
    workers : int or None, keyword-only
        How many workers; ``None``: one per GPU, or on a CPU one per usable
        core (:func:`usable_cores`). Workers are spread over the devices
        round-robin.
    devices : list of str or None, keyword-only
        Device names to use instead of the ones ``backend`` implies.
    available : list of Device or None, keyword-only
        The devices there are (default :func:`registry_devices`).

    Returns
    -------
    devices : list of str
        One per worker.
    note : str or None
        Why the workers run on the CPU where ``backend="auto"`` found no GPU
        (the caller says it once).
    """
    if workers is not None:
        workers = check_int("workers", workers, minimum=1)
    from_registry = available is None
    available = registry_devices() if from_registry else available
    note = None
    if devices is not None:
        chosen = _check_devices(devices, available)
    else:
        if not isinstance(backend, str):
            raise TypeError(f"backend must be a string, got {type(backend).__name__} {backend!r}")
        if backend == "auto":
            chosen = visible_gpus(available=available)
            if not chosen:
                chosen = [_fastest_cpu(available)]
                note = resolve("auto")[1] if from_registry else \
                    f"bbme: backend='auto' found no GPU and runs on the CPU with {chosen[0]!r}"
        elif backend in FAMILIES:
            chosen = visible_gpus(backend, available=available) or [get_backend(backend).name]
        else:
            chosen = [get_backend(backend).name]
    kinds = {d.name: d.kind for d in available}
    on_gpus = all(kinds.get(name) == "gpu" for name in chosen)
    count = workers if workers is not None else (len(chosen) if on_gpus else max(usable_cores(), len(chosen)))
    return [chosen[i % len(chosen)] for i in range(count)], note


def assign_streams(streams: int, devices, *, weights=None) -> list[int]:
    """How many of ``streams`` each device takes: equal shares, or shares proportional to ``weights``.

    Shares are whole (largest remainders, ties to the earlier device), so
    equal shares differ by at most one; a device may get none.

    Parameters
    ----------
    streams : int
    devices : list of str
    weights : list of float or None
        One per device, e.g. each device's measured frames per second.

    Returns
    -------
    list of int
        One count per device, summing to ``streams``.
    """
    streams = check_int("streams", streams, minimum=1)
    if isinstance(devices, str) or not hasattr(devices, "__len__") or not len(devices):
        raise ValueError(f"devices must be a non-empty list of backend names, got {devices!r}")
    if weights is None:
        weights = [1.0] * len(devices)
    weights = list(weights)
    if len(weights) != len(devices):
        raise ValueError(f"weights must hold one number per device ({len(devices)}), got {len(weights)}")
    for w in weights:
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not w >= 0 or w == float("inf"):
            raise ValueError(f"weights must be finite numbers >= 0, got {weights!r}")
    total = sum(weights)
    if total <= 0:
        raise ValueError(f"weights must not all be 0, got {weights!r}")
    exact = [streams * w / total for w in weights]
    counts = [int(x) for x in exact]
    by_remainder = sorted(range(len(devices)), key=lambda i: (-(exact[i] - counts[i]), i))
    for i in by_remainder[:streams - sum(counts)]:
        counts[i] += 1
    return counts


def stream_devices(streams: int, devices, *, weights=None) -> list[str]:
    """The device of each stream: :func:`assign_streams`'s shares, in contiguous runs in device order."""
    counts = assign_streams(streams, devices, weights=weights)
    return [device for device, count in zip(devices, counts) for _ in range(count)]
