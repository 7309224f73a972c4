"""Video files decoded by the GPU's hardware decoder (NVDEC), the frames staying on the GPU.

``bbme detect --decode nvdec`` reads a video with NVIDIA's ``PyNvVideoCodec``
(``pip install 'bbme[nvdec]'``): its ``SimpleDecoder`` decodes into device
memory as NV12 on the device's current Warp stream, and
:mod:`bbme.kernels.warp_nv12` converts each frame there into a (H, W, 3) BGR
Warp CUDA array, exactly as OpenCV's ``COLOR_YUV2BGR_NV12`` would, which the
detector reads in place (:mod:`bbme.frames`). No frame crosses to the host,
unless an output draws on it (``--out``, ``--panels``, ``--serve``).

Where the library, a CUDA device or the file is missing, opening raises
:class:`~bbme.sources.base.InputError` with one line saying so.
"""

from __future__ import annotations

import os
from typing import Iterator

from .base import FrameSource, InputError

__all__ = ["NvdecSource", "INSTALL_HINT"]

INSTALL_HINT = "pip install 'bbme[nvdec]' (NVIDIA's PyNvVideoCodec; needs an NVIDIA GPU and driver)"
#: Frames asked of the decoder at a time.
BATCH = 8
#: Converted frames kept in turn: a frame stays valid while the next few are decoded.
RING = 3


def _import_codec():
    try:
        import PyNvVideoCodec
    except ImportError as exc:
        raise InputError(f"--decode nvdec needs NVIDIA's PyNvVideoCodec, which cannot be imported ({exc}): "
                         f"{INSTALL_HINT}") from exc
    return PyNvVideoCodec


def _metadata(metadata, *names, default=None):
    for name in names:
        value = getattr(metadata, name, None)
        if value:
            return value
    return default


class NvdecSource(FrameSource):
    """The frames of the video file ``path``, decoded on Warp CUDA ``device``, as (H, W, 3) BGR Warp arrays.

    Parameters
    ----------
    path : str or os.PathLike
        A video file in a container (MP4, MKV, MOV, AVI...).
    device : warp.Device
        The CUDA device that decodes, converts and runs the detector.
    codec : module, optional
        The ``PyNvVideoCodec`` module (imported when not given).
    """

    def __init__(self, path, *, device, codec=None):
        super().__init__()
        import warp as wp

        from bbme.kernels import warp_nv12

        self.name = os.fspath(path)
        if not os.path.isfile(self.name):
            raise InputError(f"cannot open {self.name}: no such file (--decode nvdec reads video files)")
        codec = codec or _import_codec()
        self._wp, self._kernel, self.device = wp, warp_nv12.nv12_to_bgr, device
        stream = wp.get_stream(device) if device.is_cuda else None
        try:
            self._decoder = codec.SimpleDecoder(
                self.name, gpu_id=getattr(device, "ordinal", 0), use_device_memory=True,
                output_color_type=codec.OutputColorType.NATIVE,
                cuda_stream=int(stream.cuda_stream) if stream is not None else 0)
            metadata = self._decoder.get_stream_metadata()
        except Exception as exc:  # noqa: BLE001 - the library's own error, in one line
            raise InputError(f"cannot decode {self.name} with NVDEC: {type(exc).__name__}: {exc}") from exc
        fps = _metadata(metadata, "average_fps", "avg_frame_rate", "frame_rate")
        self.fps = float(fps) if fps else None
        count = len(self._decoder)
        self.frame_count = int(count) if count else None
        self._ring: list = []
        self._next = 0

    def _convert(self, decoded):
        """One decoded NV12 frame (DLPack or CUDA array interface) to a BGR array of the ring."""
        wp = self._wp
        nv12 = wp.from_dlpack(decoded) if hasattr(decoded, "__dlpack__") else wp.array(decoded, device=self.device)
        if nv12.ndim == 3:  # (H * 3 / 2, W, 1)
            nv12 = wp.array(ptr=nv12.ptr, dtype=wp.uint8, shape=nv12.shape[:2], strides=nv12.strides[:2],
                            device=self.device)
        rows, width = nv12.shape
        if rows % 3 or nv12.dtype != wp.uint8:
            raise InputError(f"{self.name}: the decoder gave a {nv12.dtype.__name__} frame of shape {nv12.shape}, "
                             f"not 8-bit NV12 (a 10-bit video?)")
        height = rows * 2 // 3
        if not self._ring:
            self._ring = [wp.empty((height, width, 3), dtype=wp.uint8, device=self.device) for _ in range(RING)]
        out = self._ring[self._next]
        self._next = (self._next + 1) % RING
        wp.launch(self._kernel, dim=(height, width), inputs=[nv12, out], device=self.device)
        return out

    def _frames(self) -> Iterator:
        while True:
            try:
                batch = self._decoder.get_batch_frames(BATCH)
            except Exception as exc:  # noqa: BLE001
                raise InputError(f"{self.name}: decoding failed after {self.frames_read} frames: "
                                 f"{type(exc).__name__}: {exc}") from exc
            if not batch:
                return
            for decoded in batch:
                yield self._convert(decoded)

    def close(self) -> None:
        self._decoder = None
        self._ring = []
