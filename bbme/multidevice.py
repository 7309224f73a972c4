"""Streams spread over several devices: one :class:`bbme.BatchDetector` per device, the stream axis split.

:class:`MultiDeviceBatch` takes the frames of ``streams`` streams per call,
as :class:`bbme.BatchDetector` does, and gives each device its share of the
streams (:func:`bbme.devices.assign_streams`: equal, or by
``weights``). The devices' detectors run at the same time, one thread each
(each detector is one stream of calls, and each device has its own); the
results come back in stream order, each naming the device that computed it
(``Result.backend``). On one device it is one BatchDetector.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor, wait

import numpy as np

from .detector import BatchDetector
from .devices import assign_streams, visible_gpus
from .params import check_int
from .result import Result

__all__ = ["MultiDeviceBatch"]


class MultiDeviceBatch:
    """Detect obstacles in ``streams`` streams spread over several devices.

    Parameters
    ----------
    streams : int, keyword-only
        Streams per call.
    devices : list of str or None, keyword-only
        Backend names, one per device (``["warp:cuda:0", "warp:cuda:1"]``).
        ``None``: every visible GPU (``CUDA_VISIBLE_DEVICES`` respected; see
        :mod:`bbme.devices`), else the one backend ``"auto"`` picks.
    weights : list of float or None, keyword-only
        Relative speed of each device, for shares by load (default equal).
    **options
        The keyword arguments of :class:`bbme.BatchDetector` but ``streams``
        and ``backend``.

    Attributes
    ----------
    devices : list of str
        The device of each stream.
    detectors : list of BatchDetector
        One per device that has streams, in device order.
    """

    def __init__(self, *, streams: int, devices=None, weights=None, **options):
        streams = check_int("streams", streams, minimum=1)
        if "backend" in options:
            raise TypeError("MultiDeviceBatch takes devices=[...], not backend=")
        if devices is None:
            devices = visible_gpus() or ["auto"]
        elif isinstance(devices, str) or not hasattr(devices, "__iter__"):
            raise TypeError(f"devices must be a list of backend names, got {type(devices).__name__} {devices!r}")
        devices = list(devices)
        if not devices or any(not isinstance(d, str) for d in devices):
            raise ValueError(f"devices must be a non-empty list of backend names, got {devices!r}")
        if len(set(devices)) != len(devices):
            raise ValueError(f"devices must name each device once, got {devices!r}")
        counts = assign_streams(streams, devices, weights=weights)
        self.detectors: list[BatchDetector] = []
        self._slices: list[slice] = []
        start = 0
        for device, count in zip(devices, counts):
            if count:
                self.detectors.append(BatchDetector(streams=count, backend=device, **options))
                self._slices.append(slice(start, start + count))
                start += count
        self._streams = streams
        self.devices = [d.backend for d, s in zip(self.detectors, self._slices) for _ in range(s.stop - s.start)]
        self._pool = ThreadPoolExecutor(len(self.detectors), thread_name_prefix="bbme-device") \
            if len(self.detectors) > 1 else None

    @property
    def streams(self) -> int:
        return self._streams

    def process(self, frames: np.ndarray) -> list[Result] | None:
        """Process one frame per stream, every device at once.

        Parameters
        ----------
        frames : (streams, H, W) or (streams, H, W, 3) uint8

        Returns
        -------
        list of Result (one per stream, in stream order), or None for the first frames.
        """
        if not isinstance(frames, np.ndarray):
            raise TypeError(f"frames must be a numpy.ndarray of uint8, got {type(frames).__name__}")
        if frames.ndim not in (3, 4) or frames.shape[0] != self._streams:
            raise ValueError(f"frames must have shape (streams={self._streams}, H, W) or "
                             f"({self._streams}, H, W, 3), got {frames.shape}")
        parts = [frames[s] for s in self._slices]
        if self._pool is None:  # one device, or closed: one after another
            outputs = [d.process(p) for d, p in zip(self.detectors, parts)]
        else:
            futures = [self._pool.submit(d.process, p) for d, p in zip(self.detectors, parts)]
            wait(futures)  # every device finishes its frame before an error of one is raised
            outputs = [f.result() for f in futures]
        if outputs[0] is None:
            return None
        return [result for part in outputs for result in part]

    def reset(self) -> None:
        """Start new streams on every device."""
        for detector in self.detectors:
            detector.reset()

    def close(self) -> None:
        """Stop the device threads (the detectors stay usable one after another)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()
