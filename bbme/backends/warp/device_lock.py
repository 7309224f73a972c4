"""One lock per Warp device, held around every Warp call a bbme stream makes on it.

Warp 1.19 keeps state for a device that is not per thread:

* every CPU kernel, tiles or not, stores the address of its tile storage in
  one static pointer of its module (``warp/native/tile.h``, x86-64: "Ideally
  this would be thread_local, but LLVM's JIT doesn't support TLS yet"), and
  tile kernels allocate from the storage that pointer names. Two threads in
  kernels of one module corrupt each other's tiles: "Warp CPU tile
  shared-memory allocation exceeds the 256 KiB arena", or a segmentation
  fault;
* a CPU graph capture is recorded in the process-wide ``runtime._apic_capture``,
  so every Warp call another thread makes on the CPU during a capture goes
  into that capture ("Graph capture already in progress", ``std::bad_alloc``);
* on CUDA, the streams of bbme share the device's current stream, and a
  capture on it takes in whatever another thread enqueues meanwhile.

So a bbme stream holds its device's lock while it launches, copies, allocates
or captures; waiting for a GPU happens outside it. Detectors in several
threads then never run Warp work on one device at the same time, and give
the results they give one after another. The ``split`` variant's band
threads run while their stream holds the lock, each band on kernels of its
own module (see :mod:`bbme.backends.warp.split`).

Warp calls made outside bbme's streams are not covered.
"""

from __future__ import annotations

import threading

__all__ = ["device_lock"]

_LOCKS: dict[str, threading.RLock] = {}
_GUARD = threading.Lock()


def device_lock(device) -> threading.RLock:
    """The lock of Warp device ``device`` (a ``warp.Device``), the same object for every stream on it.

    Re-entrant, so a step may call another step's launches while holding it.
    """
    key = str(device.alias)
    with _GUARD:
        lock = _LOCKS.get(key)
        if lock is None:
            lock = _LOCKS[key] = threading.RLock()
        return lock
