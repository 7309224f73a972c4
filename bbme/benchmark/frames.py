"""The frames a benchmark feeds: generated, or a real clip's, and the order they are fed in."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import numpy as np

from .specs import BenchConfig

__all__ = ["ClipUnavailable", "bench_frames", "clip_frames", "FrameFeeder"]


class ClipUnavailable(LookupError):
    """A configuration's real clip is not in the data folder (or no data folder was named)."""


@lru_cache(maxsize=1)
def _generated(config: BenchConfig) -> np.ndarray:
    from ..synthetic import SyntheticClip

    clip = SyntheticClip(config.frames, height=config.height, width=config.width, pan=2, seed=11)
    return np.stack([clip[i] for i in range(config.frames)])


def clip_frames(config: BenchConfig, data: Path | str | None) -> np.ndarray:
    """The first ``config.frames`` frames of the configuration's clip, centre-cropped to its size.

    Raises
    ------
    ClipUnavailable
        Without a data folder, or when the clip's frames are not in it.
    ValueError
        When the clip's frames are smaller than the configuration.
    """
    import cv2

    if data is None:
        raise ClipUnavailable(f"no data folder was named (--data DIR or $BBME_DATA) for the clip {config.clip}")
    frames = []
    for index in range(config.frames):
        path = Path(data) / (config.clip % index)
        image = cv2.imread(str(path), cv2.IMREAD_COLOR) if path.is_file() else None
        if image is None:
            raise ClipUnavailable(f"{path} is absent or unreadable (the clip {config.clip} of the data folder)")
        height, width = image.shape[:2]
        if height < config.height or width < config.width:
            raise ValueError(f"the clip's frames must be at least {config.width}x{config.height}, "
                             f"got {width}x{height} ({path})")
        y, x = (height - config.height) // 2, (width - config.width) // 2
        frames.append(image[y:y + config.height, x:x + config.width])
    return np.ascontiguousarray(np.stack(frames))


def bench_frames(config: BenchConfig, data: Path | str | None = None) -> np.ndarray:
    """The rotating set of ``config.frames`` frames, (n, H, W, 3) BGR uint8.

    Generated (:class:`~bbme.synthetic.SyntheticClip`: a textured pan with two
    walkers, fresh noise per frame; the last set is cached), or the clip's.
    """
    return clip_frames(config, data) if config.clip else _generated(config)


def forget_frames() -> None:
    """Drop the cached generated frames."""
    _generated.cache_clear()


class FrameFeeder:
    """Endless frames for ``batch`` streams from a rotating set, outside any timed region.

    Frames are walked forwards and backwards (0, 1, ..., n-1, n-2, ..., 1, 0,
    1, ...) so that consecutive frames are always neighbours in the clip and no
    frame follows itself. Stream ``j`` of a batch runs ``3 j`` frames ahead of
    stream 0, so the streams differ from one another.

    Parameters
    ----------
    frames : (n, H, W, 3) uint8
    batch : int
    """

    def __init__(self, frames: np.ndarray, batch: int = 1):
        n = len(frames)
        self.frames = frames
        self.batch = batch
        self.order = list(range(n)) + list(range(n - 2, 0, -1)) if n > 1 else [0]
        self.position = 0
        # Two buffers taken in turn: a batch being filled is never one a device may still read.
        self._buffers = [np.empty((batch,) + frames.shape[1:], np.uint8) for _ in range(2)] if batch > 1 else []
        self._turn = 0

    def index(self, offset: int = 0) -> int:
        return self.order[(self.position + offset) % len(self.order)]

    def next(self) -> np.ndarray:
        """The next frames, (batch, H, W, 3) uint8."""
        if self.batch == 1:
            out = self.frames[self.index()][None]
        else:
            out = self._buffers[self._turn]
            self._turn ^= 1
            for j in range(self.batch):
                out[j] = self.frames[self.index(3 * j)]
        self.position += 1
        return out

    def frame_sets(self, count: int) -> np.ndarray:
        """``count`` consecutive inputs, (count, batch, H, W, 3), for :meth:`Stream.preload`."""
        return np.stack([self.next().copy() for _ in range(count)])
