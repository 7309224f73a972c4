"""Generated test clips: a textured scene seen by a panning camera, with people walking in.

Frames are realistic enough for tests, benchmarks and the demo: a
multi-scale textured background that shifts by a whole number of pixels per
frame (the robot turning), textured figures that move faster and grow (people
approaching), and fresh sensor noise in every frame, so no two frames repeat.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .params import check_int

__all__ = ["Walker", "SyntheticClip", "textured_image"]


def textured_image(height: int, width: int, rng: np.random.Generator, *, channels: int = 3) -> np.ndarray:
    """A natural-looking texture: smoothed noise at several scales plus edges, uint8."""
    acc = np.zeros((height, width, channels), np.float32)
    for cell, weight in ((64, 1.0), (16, 0.7), (4, 0.5), (1, 0.25)):
        small = rng.standard_normal(((height + cell - 1) // cell + 1, (width + cell - 1) // cell + 1, channels))
        up = cv2.resize(small.astype(np.float32), (small.shape[1] * cell, small.shape[0] * cell),
                        interpolation=cv2.INTER_CUBIC)
        if up.ndim == 2:
            up = up[..., None]
        acc += weight * up[:height, :width]
    acc = (acc - acc.mean()) / (acc.std() + 1e-6)
    return np.clip(128 + 45 * acc, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class Walker:
    """A figure in the scene, moving ``speed`` pixels per frame (positive to the right)
    and growing by ``growth`` per frame (approaching the camera).

    ``x``, ``y``: centre at frame 0 in output pixels; ``width``, ``height``: size at frame 0.
    """

    x: float
    y: float
    width: float
    height: float
    speed: float
    growth: float = 0.01


class SyntheticClip:
    """A reproducible generated clip; ``clip[i]`` is frame ``i`` (H, W, 3) BGR uint8.

    Parameters
    ----------
    frames : int
        Number of frames.
    height, width : int
        Frame size in pixels (default 480x640, the paper's camera).
    pan : int
        Background shift per frame in pixels (the camera's own motion).
    walkers : sequence of Walker or None
        The moving figures; ``None`` places one person approaching from the
        right of the centre and one from the left.
    noise : float
        Standard deviation of the per-frame sensor noise, in grey levels.
    seed : int
    """

    def __init__(self, frames: int = 60, *, height: int = 480, width: int = 640, pan: int = 2,
                 walkers=None, noise: float = 2.0, seed: int = 0):
        self.frames = check_int("frames", frames, minimum=1)
        self.height = check_int("height", height, minimum=8)
        self.width = check_int("width", width, minimum=8)
        self.pan = int(pan)
        self.noise = float(noise)
        self.seed = int(seed)
        rng = np.random.default_rng(seed)
        margin = abs(self.pan) * self.frames + 1
        self._background = textured_image(self.height, self.width + margin, rng)
        self._margin = margin
        if walkers is None:
            w, h = self.width, self.height
            walkers = (
                Walker(x=0.62 * w, y=0.55 * h, width=0.16 * w, height=0.55 * h, speed=-0.012 * w, growth=0.012),
                Walker(x=0.18 * w, y=0.6 * h, width=0.1 * w, height=0.4 * h, speed=0.008 * w, growth=0.004),
            )
        self.walkers = tuple(walkers)
        self._skins = [textured_image(64, 32, np.random.default_rng(seed + 1 + i)) for i in range(len(self.walkers))]

    def __len__(self) -> int:
        return self.frames

    def __iter__(self):
        for i in range(self.frames):
            yield self[i]

    def boxes(self, index: int) -> list[tuple[int, int, int, int]]:
        """Ground truth: each walker's box ``(x0, y0, x1, y1)`` in frame ``index``, clipped to the frame."""
        out = []
        for x0, y0, x1, y1 in self._unclipped_boxes(index):
            x0, y0 = max(x0, 0), max(y0, 0)
            x1, y1 = min(x1, self.width), min(y1, self.height)
            if x1 > x0 and y1 > y0:
                out.append((x0, y0, x1, y1))
        return out

    def __getitem__(self, index: int) -> np.ndarray:
        if not 0 <= index < self.frames:
            raise IndexError(f"frame index must be in [0, {self.frames}), got {index}")
        # The camera pans right by `pan` px a frame, so the scene moves left in the image.
        start = self.pan * index if self.pan >= 0 else self._margin - 1 + self.pan * index
        frame = self._background[:, start:start + self.width].copy()
        for walker, skin, box in zip(self.walkers, self._skins, self._unclipped_boxes(index)):
            x0, y0, x1, y1 = box
            if x1 <= x0 or y1 <= y0:
                continue
            sprite = cv2.resize(skin, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
            shape = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.ellipse(shape, ((x1 - x0) // 2, (y1 - y0) // 2), ((x1 - x0) // 2, (y1 - y0) // 2), 0, 0, 360, 255, -1)
            fx0, fy0 = max(x0, 0), max(y0, 0)
            fx1, fy1 = min(x1, self.width), min(y1, self.height)
            if fx1 <= fx0 or fy1 <= fy0:
                continue
            sub = (slice(fy0 - y0, fy1 - y0), slice(fx0 - x0, fx1 - x0))
            region = frame[fy0:fy1, fx0:fx1]
            region[shape[sub] > 0] = sprite[sub][shape[sub] > 0]
        if self.noise > 0:
            rng = np.random.default_rng((self.seed, index))
            noisy = frame.astype(np.int16) + rng.normal(0, self.noise, frame.shape).round().astype(np.int16)
            frame = np.clip(noisy, 0, 255).astype(np.uint8)
        return frame

    def _unclipped_boxes(self, index):
        for walker in self.walkers:
            g = 1 + walker.growth * index
            w, h = walker.width * g, walker.height * g
            cx = walker.x + walker.speed * index
            yield (int(round(cx - w / 2)), int(round(walker.y - h / 2)),
                   int(round(cx + w / 2)), int(round(walker.y + h / 2)))
