"""Which CUDA arrays a Warp CUDA backend reads in place, checked before any device work (see :mod:`bbme.frames`)."""

from __future__ import annotations

from ...frames import Frames, check_device_layout, check_values, cuda_pointer_device
from .device_lock import device_lock

__all__ = ["accept_cuda_frames"]


def accept_cuda_frames(backend, frames: Frames, name: str, *, batch: int | None) -> Frames:
    """``frames`` (a CUDA array) resolved for ``backend``, or an error naming what was expected and received.

    The array must be on the backend's device: by DLPack's device where the
    array speaks it, else by the driver's record of the pointer. A DLPack
    tensor is viewed here, on the device's current Warp stream (the one bbme's
    kernels run on), so that its producer orders it before that stream's work.
    """
    import warp as wp

    ordinal = backend.device.ordinal
    where = frames.device
    if where is None and frames.resolved:
        where = cuda_pointer_device(frames.pointer)
    if where is not None and where != ordinal:
        raise ValueError(f"{name} is {frames.describe()}, but backend {backend.name!r} runs on cuda:{ordinal}; "
                         f"move it there (or use backend 'warp:cuda:{where}')")
    if frames.resolved:
        return frames
    try:
        with device_lock(backend.device):
            view = wp.from_dlpack(frames.source)
    except Exception as exc:  # noqa: BLE001 - Warp's own error, reported as the input's
        raise TypeError(f"{name} is a DLPack CUDA tensor that Warp cannot view ({type(exc).__name__}: {exc})") from exc
    check_values(wp.dtype_to_numpy(view.dtype), view.shape, name, batch=batch)
    resolved = frames.with_layout(view.shape, view.strides, view.ptr, view=view)
    check_device_layout(resolved, name, batch=batch)
    return resolved
