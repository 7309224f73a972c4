"""Frame interop: what the detectors accept as a frame, classified and checked before any device work.

A frame (or, for :class:`~bbme.BatchDetector`, a batch of frames) may be

* a ``numpy.ndarray``;
* any host array that speaks DLPack (``__dlpack__`` on the CPU: PyTorch CPU
  tensors, Warp CPU arrays, JAX CPU arrays...), read through
  ``numpy.from_dlpack`` without a copy and then treated as the same values in
  NumPy;
* a CUDA array: anything with ``__cuda_array_interface__`` (CuPy, PyTorch
  CUDA tensors, Numba, Warp CUDA arrays) or a DLPack CUDA tensor (JAX). One
  whose interface names the producer's stream (CuPy, Numba) is read through
  the interface; the others through DLPack where they speak it (PyTorch's
  interface names no stream), so that the producer's work is ordered before
  the detector's either way; Warp's own CUDA arrays as they are (their
  order is Warp's current stream, on which a Warp backend runs);
* a ``pyopencl.array.Array``.

:func:`as_frames` classifies the input into :class:`Frames` and checks what
can be checked without a device: dtype ``uint8`` and the layouts of host
frames, (H, W) grey or (H, W, 3) BGR. Each backend then says whether it can
read the frames where they are (:meth:`bbme.backends.base.Backend.accept_frames`):
a CUDA array only on a Warp CUDA backend of the same device, a pyopencl
array only on the OpenCL backend of its context. Device frames must be
C-contiguous or *pitched* (each row ``W * C`` contiguous bytes, rows
``pitch >= W * C`` bytes apart, frames of a batch ``>= H * pitch`` apart), as
a pitched allocation or a crop of a wider frame is.

Every error is a ``TypeError`` or ``ValueError`` naming the input, what was
expected and what was received.
"""

from __future__ import annotations

import ctypes
from dataclasses import dataclass, replace

import numpy as np

__all__ = ["Frames", "as_frames", "check_values", "check_device_layout", "frames_to_host", "cuda_pointer_device",
           "DLPACK_CPU", "DLPACK_CUDA"]

#: DLPack device types (``dlpack.h``) read here.
DLPACK_CPU, DLPACK_CUDA, DLPACK_CUDA_HOST, DLPACK_CUDA_MANAGED = 1, 2, 3, 13
_DLPACK_HOST = (DLPACK_CPU, DLPACK_CUDA_HOST)
_DLPACK_NAMES = {4: "OpenCL", 7: "Vulkan", 8: "Metal", 9: "VPI", 10: "ROCm", 11: "ROCm host", 14: "oneAPI"}

ACCEPTED = ("a uint8 array: numpy.ndarray, a DLPack or __cuda_array_interface__ array "
            "(PyTorch, CuPy, Warp, Numba, JAX), or a pyopencl.array.Array")


@dataclass(slots=True)
class Frames:
    """One input, classified (made once per frame: a plain slotted dataclass, cheap to build).

    Attributes
    ----------
    location : str
        ``"host"``, ``"cuda"`` or ``"opencl"``.
    protocol : str
        How it was read: ``"numpy"``, ``"dlpack"``, ``"cuda_array_interface"``, ``"warp"`` (a Warp CUDA
        array) or ``"pyopencl"``.
    shape : tuple of int, or None
        (H, W[, 3]), or (batch, H, W[, 3]); ``None`` for a DLPack CUDA tensor
        until a backend views it (:attr:`resolved`).
    strides : tuple of int, or None
        In bytes, as ``shape``.
    host : ndarray or None
        Host frames: the values, C-contiguous.
    pointer : int
        CUDA frames: the address of the first element.
    device : int or None
        CUDA frames: the device ordinal, where the input says it.
    stream : int or None
        CUDA frames from ``__cuda_array_interface__``: the producer's stream
        (1 the legacy default stream, 2 the per-thread default stream, else
        a ``cudaStream_t``), ``None`` where the producer asks for no wait.
    source : object
        The caller's object, kept referenced while the frames are in use.
    view : object
        A ``warp.array`` over device frames: a Warp CUDA array itself, or a
        Warp backend's view of a DLPack tensor, made to resolve it.
    batched_from : int or None
        Set by :meth:`batched`: the frame's number of dimensions before the
        leading batch axis of 1 was added.
    """

    location: str
    protocol: str
    shape: tuple | None
    strides: tuple | None
    source: object
    host: np.ndarray | None = None
    pointer: int = 0
    device: int | None = None
    stream: int | None = None
    view: object = None
    batched_from: int | None = None

    @property
    def resolved(self) -> bool:
        """Whether shape and strides are known (only a DLPack CUDA tensor waits for a backend's view)."""
        return self.shape is not None

    @property
    def type_name(self) -> str:
        kind = type(self.source)
        return kind.__name__ if kind.__module__ == "builtins" else f"{kind.__module__.split('.')[0]}.{kind.__name__}"

    def describe(self) -> str:
        """The frames in words: ``a CUDA array on cuda:1 (cupy.ndarray)``."""
        if self.location == "host":
            return f"host memory ({self.type_name})"
        if self.location == "cuda":
            where = f" on cuda:{self.device}" if self.device is not None else ""
            return f"a CUDA array{where} ({self.type_name})"
        queue = self.source.queue
        device = queue.device if queue is not None else self.source.context.devices[0]
        return f"a pyopencl array on {device.name.strip()} ({self.type_name})"

    def with_layout(self, shape, strides, pointer: int, view=None) -> "Frames":
        """The frames with the layout a backend's ``view`` of them gave."""
        return replace(self, shape=tuple(int(s) for s in shape), strides=tuple(int(s) for s in strides),
                       pointer=int(pointer), view=view)

    def batched(self) -> "Frames":
        """One frame (H, W[, 3]) as a batch of one, (1, H, W[, 3]), as streams take them."""
        height, pitch = self.shape[0], self.strides[0]
        return replace(self, shape=(1, *self.shape), strides=(max(1, height) * pitch, *self.strides),
                       host=None if self.host is None else self.host[None], batched_from=len(self.shape))

    @property
    def channels(self) -> int:
        """1 for grey, 3 for BGR, of batch-leading frames (batch, H, W[, 3])."""
        return 3 if len(self.shape) == 4 else 1

    def layout4(self) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Shape and byte strides of batch-leading frames as (batch, H, W, channels)."""
        if len(self.shape) == 4:
            return self.shape, self.strides
        return (*self.shape, 1), (*self.strides, 1)

    @property
    def contiguous(self) -> bool:
        """Whether the (batch-leading) frames are C-contiguous."""
        shape, strides = self.layout4()
        expected, step = [], 1
        for size in reversed(shape):
            expected.append(step)
            step *= size
        return all(size == 1 or s == e for size, s, e in zip(shape, strides, reversed(expected)))


def _type_name(value) -> str:
    return type(value).__name__


def check_values(dtype, shape, name: str, *, batch: int | None, values: np.ndarray | None = None) -> None:
    """The checks of :func:`bbme.params.check_frame`, on a dtype and a shape (``values`` for the NaN check).

    With ``batch``, ``shape`` is (batch, H, W[, 3]) and the frame checks use ``name[i]``.
    """
    if batch is not None:
        if len(shape) not in (3, 4) or shape[0] != batch:
            raise ValueError(f"{name} must have shape (streams={batch}, H, W) or ({batch}, H, W, 3), "
                             f"got {tuple(shape)}")
        name, shape, values = f"{name}[i]", shape[1:], None if values is None else values[0]
    dtype = np.dtype(dtype)
    if dtype != np.uint8:
        if values is not None and dtype.kind in "fc" and values.size and not np.all(np.isfinite(values)):
            raise ValueError(f"{name} must be a uint8 image; got {dtype} containing NaN or infinite values")
        raise TypeError(f"{name} must have dtype uint8, got {dtype}")
    if len(shape) == 3:
        if shape[2] != 3:
            raise ValueError(f"{name} must have 3 channels (BGR) when 3-dimensional, got shape {tuple(shape)}")
    elif len(shape) != 2:
        raise ValueError(f"{name} must be 2-dimensional (H, W) grey or 3-dimensional (H, W, 3) BGR, "
                         f"got {len(shape)} dimensions with shape {tuple(shape)}")


def check_device_layout(frames: Frames, name: str, *, batch: int | None) -> None:
    """Device frames must be C-contiguous or pitched (see the module docstring); ``ValueError`` otherwise."""
    shape, strides = frames.shape, frames.strides
    frame_dims = len(shape) - (0 if batch is None else 1)
    channels = 3 if frame_dims == 3 else 1
    height, width = shape[-frame_dims], shape[-frame_dims + 1]
    row_bytes = width * channels
    inner = (channels, 1) if channels == 3 else (1,)
    outer = tuple(strides[:len(strides) - len(inner)])  # (pitch,) or (frame stride, pitch)
    pitch = outer[-1]
    inner_sizes = shape[len(outer):]
    ok = all(size == 1 or step == want for size, step, want in zip(inner_sizes, strides[len(outer):], inner))
    ok = ok and (pitch >= row_bytes or height == 1)
    if ok and len(outer) == 2:  # a batch: frames at least H rows apart
        ok = outer[0] >= height * pitch or shape[0] == 1
    if not ok:
        expected = f"({row_bytes}, {channels}, 1)" if channels == 3 else f"({row_bytes}, 1)"
        raise ValueError(
            f"{name} on the device must be C-contiguous or pitched (strides {expected} bytes, or a row pitch "
            f">= {row_bytes} in place of {row_bytes}); got shape {tuple(shape)} with strides {tuple(strides)} bytes")


def is_pyopencl_array(value) -> bool:
    module = type(value).__module__ or ""
    if not module.startswith("pyopencl"):
        return False
    import pyopencl.array

    return isinstance(value, pyopencl.array.Array)


def _cuda_interface(value):
    try:
        return getattr(value, "__cuda_array_interface__", None)
    except Exception:  # noqa: BLE001 - a property that refuses (a CPU tensor) means "not a CUDA array"
        return None


def _dlpack_device(value):
    probe = getattr(value, "__dlpack_device__", None)
    if probe is None or not hasattr(value, "__dlpack__"):
        return None
    kind, ordinal = probe()
    return int(kind), int(ordinal)


def _is_warp_cuda_array(value) -> bool:
    # By module first: importing nothing, and cheap for every other kind of input.
    if not (type(value).__module__ or "").startswith("warp"):
        return False
    import warp as wp

    return isinstance(value, wp.array) and value.device.is_cuda


def _from_warp(value, name: str) -> tuple[Frames, np.dtype]:
    """A Warp CUDA array as it is: its pointer, layout and device, no DLPack view."""
    import warp as wp

    try:
        dtype = np.dtype(wp.dtype_to_numpy(value.dtype))
    except (TypeError, KeyError) as exc:  # a vector or struct type: no NumPy scalar
        raise TypeError(f"{name} must have dtype uint8, got a Warp array of {value.dtype.__name__}") from exc
    frames = Frames(location="cuda", protocol="warp", shape=tuple(value.shape), strides=tuple(value.strides),
                    source=value, pointer=int(value.ptr or 0), device=value.device.ordinal, view=value)
    return frames, dtype


def _from_cuda_interface(value, interface: dict, name: str) -> tuple[Frames, np.dtype]:
    for key in ("shape", "typestr", "data"):
        if key not in interface:
            raise TypeError(f"{name}'s __cuda_array_interface__ has no {key!r} entry ({_type_name(value)})")
    if interface.get("mask") is not None:
        raise TypeError(f"{name} must not be a masked CUDA array ({_type_name(value)})")
    dtype = np.dtype(interface["typestr"])
    shape = tuple(int(s) for s in interface["shape"])
    strides = interface.get("strides")
    if strides is None:  # C-contiguous
        strides = tuple(int(np.prod(shape[i + 1:], dtype=np.int64)) * dtype.itemsize for i in range(len(shape)))
    device = _dlpack_device(value)
    stream = interface.get("stream")
    return Frames(location="cuda", protocol="cuda_array_interface", shape=shape, strides=tuple(int(s) for s in strides),
                  source=value, pointer=int(interface["data"][0]), stream=None if stream is None else int(stream),
                  device=device[1] if device is not None and device[0] in (DLPACK_CUDA, DLPACK_CUDA_MANAGED) else None
                  ), dtype


def as_frames(value, *, name: str = "frame", batch: int | None = None) -> Frames:
    """Classify ``value`` and check its dtype and shape (layout too for host frames).

    Parameters
    ----------
    value : array
        One frame (H, W) or (H, W, 3) uint8, or with ``batch`` a batch of
        them, (batch, H, W[, 3]); see the module docstring for the kinds.
    name : str
        How errors call it.
    batch : int or None
        The number of streams of a batch (None: one frame).

    Returns
    -------
    Frames
        Host frames come back as C-contiguous NumPy values in ``host``.

    Raises
    ------
    TypeError, ValueError
        Naming ``name``, what was expected and what was received.
    """
    if isinstance(value, np.ndarray):
        check_values(value.dtype, value.shape, name, batch=batch, values=value)
        return Frames(location="host", protocol="numpy", shape=value.shape, strides=value.strides, source=value,
                      host=np.ascontiguousarray(value))
    if is_pyopencl_array(value):
        check_values(value.dtype, value.shape, name, batch=batch)
        frames = Frames(location="opencl", protocol="pyopencl", shape=tuple(value.shape),
                        strides=tuple(value.strides), source=value)
        check_device_layout(frames, name, batch=batch)
        return frames
    if _is_warp_cuda_array(value):
        frames, dtype = _from_warp(value, name)
        check_values(dtype, frames.shape, name, batch=batch)
        check_device_layout(frames, name, batch=batch)
        return frames
    interface = _cuda_interface(value)
    # A CUDA array that names its producer's stream is read by its interface; one that does not (PyTorch's,
    # Warp's) through DLPack where it speaks it, which orders it before the consumer's stream.
    if interface is not None and (interface.get("stream") is not None or not hasattr(value, "__dlpack__")):
        frames, dtype = _from_cuda_interface(value, interface, name)
        check_values(dtype, frames.shape, name, batch=batch)
        check_device_layout(frames, name, batch=batch)
        return frames
    device = _dlpack_device(value) if hasattr(value, "__dlpack__") else None
    if device is not None:
        kind, ordinal = device
        if kind in _DLPACK_HOST:
            try:
                host = np.from_dlpack(value)
            except (TypeError, ValueError, RuntimeError, BufferError) as exc:
                raise TypeError(f"{name} speaks DLPack but NumPy cannot read it ({_type_name(value)}: {exc})") from exc
            check_values(host.dtype, host.shape, name, batch=batch, values=host)
            return Frames(location="host", protocol="dlpack", shape=host.shape, strides=host.strides,
                          source=value, host=np.ascontiguousarray(host))
        if kind in (DLPACK_CUDA, DLPACK_CUDA_MANAGED):
            # Shape and strides come with the backend's view, on the backend's stream (__dlpack__(stream=...)).
            return Frames(location="cuda", protocol="dlpack", shape=None, strides=None, source=value, device=ordinal)
        where = _DLPACK_NAMES.get(kind, f"DLPack device type {kind}")
        raise TypeError(f"{name} must be in host memory, on a CUDA device or an OpenCL array; got a DLPack array "
                        f"on {where} device {ordinal} ({_type_name(value)})")
    raise TypeError(f"{name} must be {ACCEPTED}, got {_type_name(value)}")


def frames_to_host(frames: Frames) -> np.ndarray:
    """The values of ``frames`` as a C-contiguous host array of their shape: a copy of device frames.

    For the CPU stream of a fallback, and the host copy it keeps of the
    previous frame (see :mod:`bbme.backends.fallback`).
    """
    if frames.location == "host":
        return frames.host
    if frames.location == "opencl":
        import pyopencl as cl

        array = frames.source
        # The bytes the (possibly pitched) frames span, read at once, then viewed with their strides.
        span = 1 + sum((n - 1) * s for n, s in zip(frames.shape, frames.strides))
        raw = np.empty(span, np.uint8)
        queue = array.queue if array.queue is not None else cl.CommandQueue(array.context)
        cl.enqueue_copy(queue, raw, array.base_data, src_offset=array.offset, wait_for=array.events or None,
                        is_blocking=True)
        return np.ascontiguousarray(np.lib.stride_tricks.as_strided(raw, frames.shape, frames.strides))
    import warp as wp

    shape, strides = frames.layout4()
    device = f"cuda:{frames.device}" if frames.device is not None else "cuda"
    view = wp.array(ptr=frames.pointer, dtype=wp.uint8, shape=shape, strides=strides, device=device)
    return np.ascontiguousarray(view.numpy().reshape(frames.shape))


# -- CUDA pointers -----------------------------------------------------------------------------------

_CU_POINTER_ATTRIBUTE_DEVICE_ORDINAL = 9


def cuda_pointer_device(pointer: int) -> int | None:
    """The ordinal of the CUDA device holding ``pointer`` (the driver's ``cuPointerGetAttribute``),
    or ``None`` where the driver cannot tell (no driver, an unknown pointer)."""
    try:
        driver = ctypes.CDLL("libcuda.so.1")
    except OSError:
        return None
    ordinal = ctypes.c_int(-1)
    status = driver.cuPointerGetAttribute(ctypes.byref(ordinal), ctypes.c_int(_CU_POINTER_ATTRIBUTE_DEVICE_ORDINAL),
                                          ctypes.c_uint64(pointer))
    return ordinal.value if status == 0 and ordinal.value >= 0 else None
