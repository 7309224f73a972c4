"""Sampling textures at arbitrary points: mip pyramids packed in one atlas, looked up with ``cv2.remap``.

A surface seen at a distance covers many texels per pixel; sampling its
full-resolution texture there would alias (a shimmer that moves differently
from the surface and fools block matching). Each texture is therefore kept as
a pyramid of 2x2 box-filtered levels and every look-up blends the two levels
that bracket the pixel's footprint (trilinear filtering). All levels of all
textures of a scene sit in one atlas image, each with a one-texel border
(wrapped for tiles, repeated for light maps), so a whole frame is two
``cv2.remap`` calls.

Coordinates are in level-0 texels with OpenCV's convention (texel ``i``'s
centre at ``i``).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["mip_levels", "Atlas", "remap_points"]

# cv2.remap needs image and map sides below 32767; points are laid out in rows of this many.
_ROW = 1024
_MAX_SIDE = 32000


def remap_points(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``image`` at the points ``(x, y)`` (borders repeated).

    Parameters
    ----------
    image : (H, W) or (H, W, C) uint8 or float32
    x, y : (N,) float32
        Column and row of each point, in texels, within -32000..32000.

    Returns
    -------
    (N,) or (N, C) float32
    """
    n = x.shape[0]
    channels = () if image.ndim == 2 else (image.shape[2],)
    if n == 0:
        return np.zeros((0,) + channels, np.float32)
    rows = -(-n // _ROW)
    mx = np.zeros(rows * _ROW, np.float32)
    my = np.zeros(rows * _ROW, np.float32)
    mx[:n] = x
    my[:n] = y
    out = cv2.remap(image, mx.reshape(rows, _ROW), my.reshape(rows, _ROW), cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE)
    return out.reshape((rows * _ROW,) + channels)[:n].astype(np.float32, copy=False)


def mip_levels(image: np.ndarray) -> list[np.ndarray]:
    """``image`` and its 2x2 box-filtered reductions, down to 4 texels on the shorter side."""
    levels = [image]
    current = image
    while min(current.shape[:2]) >= 8 and current.shape[0] % 2 == 0 and current.shape[1] % 2 == 0:
        h, w = current.shape[:2]
        # INTER_AREA at exactly half size is the mean of each 2x2 cell.
        current = cv2.resize(current, (w // 2, h // 2), interpolation=cv2.INTER_AREA)
        levels.append(current)
    return levels


class Atlas:
    """Several textures, each a list of levels, packed into one image.

    Parameters
    ----------
    textures : list of list of (h, w[, C]) arrays
        Per texture, its levels (level ``l`` is half the size of ``l - 1``);
        all of one dtype and channel count.
    texels_per_metre : list of float
        World scale of each texture's level 0.
    wrap : bool
        Tile each texture (periodic textures) rather than clamping at its edge.
    """

    def __init__(self, textures: list[list[np.ndarray]], texels_per_metre: list[float], *, wrap: bool):
        if not textures or len(textures) != len(texels_per_metre):
            raise ValueError("textures and texels_per_metre must be non-empty lists of the same length")
        self.wrap = wrap
        self.texels_per_metre = np.asarray(texels_per_metre, np.float32)
        mode = "wrap" if wrap else "edge"
        deepest = max(len(t) for t in textures)
        count = len(textures)
        shape = (count, deepest)
        self.ox = np.zeros(shape, np.float32)
        self.oy = np.zeros(shape, np.float32)
        self.w = np.ones(shape, np.float32)
        self.h = np.ones(shape, np.float32)
        self.top = np.array([len(t) - 1 for t in textures], np.int32)
        placed = []  # (y, x, padded level)
        col_x, col_w, y = 0, 0, 0
        for i, levels in enumerate(textures):
            padded = [np.pad(lv, ((1, 1), (1, 1)) + ((0, 0),) * (lv.ndim - 2), mode=mode) for lv in levels]
            block_w = padded[0].shape[1] + (padded[1].shape[1] if len(padded) > 1 else 0)
            block_h = max(padded[0].shape[0], sum(p.shape[0] for p in padded[1:]))
            if y + block_h > _MAX_SIDE:
                col_x, y, col_w = col_x + col_w, 0, 0
            positions = [(y, col_x)]
            yy = y
            for p in padded[1:]:
                positions.append((yy, col_x + padded[0].shape[1]))
                yy += p.shape[0]
            for lv, (py, px), p in zip(range(len(levels)), positions, padded):
                placed.append((py, px, p))
                self.ox[i, lv], self.oy[i, lv] = px + 1, py + 1
                self.h[i, lv], self.w[i, lv] = levels[lv].shape[:2]
            for lv in range(len(levels), deepest):  # deeper than this texture goes: its top level
                self.ox[i, lv], self.oy[i, lv] = self.ox[i, lv - 1], self.oy[i, lv - 1]
                self.w[i, lv], self.h[i, lv] = self.w[i, lv - 1], self.h[i, lv - 1]
            y += block_h
            col_w = max(col_w, block_w)
        height = max(py + p.shape[0] for py, _, p in placed)
        width = max(px + p.shape[1] for _, px, p in placed)
        if height > 32767 or width > 32767:
            raise ValueError(f"textures do not fit one atlas ({height}x{width} texels)")
        first = textures[0][0]
        self.image = np.zeros((height, width) + first.shape[2:], first.dtype)
        for py, px, p in placed:
            self.image[py:py + p.shape[0], px:px + p.shape[1]] = p
        # Texel i of level l is at level-0 coordinate (i + 0.5) * 2**l - 0.5: per level, x * 2**-l + offset.
        steps = _INVERSE_STEPS[:deepest]
        self._offset_x = (self.ox + 0.5 * steps - 0.5).astype(np.float32).ravel()
        self._offset_y = (self.oy + 0.5 * steps - 0.5).astype(np.float32).ravel()

    def mean_colour(self, texture: int) -> np.ndarray:
        """The average value of one texture (its top level's mean)."""
        lv = int(self.top[texture])
        y, x = int(self.oy[texture, lv]), int(self.ox[texture, lv])
        h, w = int(self.h[texture, lv]), int(self.w[texture, lv])
        block = self.image[y:y + h, x:x + w].astype(np.float32)
        return block.reshape(h * w, -1).mean(axis=0)

    def sample(self, texture: np.ndarray, u: np.ndarray, v: np.ndarray,
               footprint: np.ndarray | None = None) -> np.ndarray:
        """Samples at surface coordinates in metres.

        Parameters
        ----------
        texture : (N,) int
            Which texture each point reads.
        u, v : (N,) float32
            Coordinates in metres along the texture's columns and rows.
        footprint : (N,) float32 or None
            Size of one pixel on the surface, in metres: picks and blends the
            two mip levels around it. None reads level 0 only.

        Returns
        -------
        (N, C) or (N,) float32
        """
        texture = texture.astype(np.int32, copy=False)
        tpm = self._per_texture(self.texels_per_metre, texture)
        x = u * tpm
        y = v * tpm
        w0 = self._per_texture(self.w[:, 0], texture)
        h0 = self._per_texture(self.h[:, 0], texture)
        # Brought into level 0's period (or range) once: every level's one-texel border then covers the rest.
        if self.wrap:
            x -= np.floor(x / w0) * w0
            y -= np.floor(y / h0) * h0
        else:
            x = np.clip(x, 0, w0 - 1)
            y = np.clip(y, 0, h0 - 1)
        first = texture * np.int32(self.ox.shape[1])
        if footprint is None:
            return remap_points(self.image, *self._coords(first, np.zeros_like(first), x, y))
        level = np.log2(np.maximum(footprint * tpm, np.float32(1.0)), dtype=np.float32)
        top = self._per_texture(self.top, texture)
        np.minimum(level, top, out=level, casting="unsafe")
        base = level.astype(np.int32)
        frac = level - base
        lo = remap_points(self.image, *self._coords(first, base, x, y))
        hi = remap_points(self.image, *self._coords(first, np.minimum(base + 1, top), x, y))
        if lo.ndim == 2:
            frac = frac[:, None]
        hi -= lo
        hi *= frac
        lo += hi
        return lo

    @staticmethod
    def _per_texture(table: np.ndarray, texture: np.ndarray):
        """``table[texture]``, as a scalar when every texture has the same value."""
        if (table == table[0]).all():
            return table.dtype.type(table[0])
        return np.take(table, texture)

    def _coords(self, first, level, x, y):
        """Atlas coordinates of level-0 texel coordinates ``x, y`` at ``level`` of each point's texture."""
        key = first + level
        scale = np.take(_INVERSE_STEPS, level)
        return x * scale + np.take(self._offset_x, key), y * scale + np.take(self._offset_y, key)


# 2 ** -level for every level a texture can have.
_INVERSE_STEPS = np.exp2(-np.arange(32, dtype=np.float32)).astype(np.float32)
