"""Procedural surface textures in world units: tileable, seeded, from rich to nearly flat.

Every texture is one square tile of :data:`TILE_METRES` a side, periodic in
both directions, so a surface of any size is covered without seams. Patterns
are defined in metres and their periods are fitted to divide the tile, so a
stripe period of 0.1 m really is 0.1 m on the wall: its period in the image
follows from the distance, as it does for a real camera. Rows run from the top
of the tile (height ``TILE_METRES``) down to the floor (height 0), so walls
stand the right way up.

Kinds (``Texture.kind``):

``natural``
    multi-scale noise with a 1/f spectrum (concrete, stone, carpet): rich.
``wood``
    floor planks with grain along them, staggered joints.
``flat``
    almost uniform paint with faint noise: the poorest texture.
``stripes``
    vertical stripes (wallpaper, blinds, radiators): repeats horizontally.
``tiles``
    square tiles with grout lines (floors, ceilings).
``bricks``
    running-bond bricks with mortar.
``shelving``
    shelves of books and boxes between uprights (libraries, shops, stores).
``posters``
    painted wall with posters, doors, frames and a skirting board: sharp edges.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import fft as sfft

from .scene_checks import check_choice, check_colour, check_number

__all__ = ["TILE_METRES", "TEXTURE_KINDS", "Texture", "build_texture"]

#: Side of one texture tile in metres; walls may be at most this high.
TILE_METRES = 4.0

TEXTURE_KINDS = ("natural", "wood", "flat", "stripes", "tiles", "bricks", "shelving", "posters")


@dataclass(frozen=True)
class Texture:
    """A surface's appearance.

    Parameters
    ----------
    kind : str
        One of :data:`TEXTURE_KINDS`.
    colour : (b, g, r) ints 0..255
        Base colour.
    contrast : float, 0..1
        Strength of the pattern: 0 leaves the base colour almost alone, 1 is
        strong (black-and-white stripes, high-contrast posters).
    scale : float, metres
        Feature size: the largest blobs (``natural``), the period (``stripes``,
        ``tiles``), brick or plank width, the spacing of shelf uprights, the
        size of posters. Fitted so a whole number of periods fills the tile.
    """

    kind: str = "natural"
    colour: tuple = (128, 128, 128)
    contrast: float = 0.5
    scale: float = 0.5

    def __post_init__(self) -> None:
        check_choice("texture kind", self.kind, TEXTURE_KINDS)
        object.__setattr__(self, "colour", check_colour("texture colour", self.colour))
        object.__setattr__(self, "contrast", check_number("texture contrast", self.contrast, minimum=0.0, maximum=1.0))
        object.__setattr__(self, "scale", check_number("texture scale", self.scale, minimum=0.01,
                                                       maximum=TILE_METRES))


def build_texture(texture: Texture, *, texels_per_metre: int, seed) -> np.ndarray:
    """Render ``texture`` into one tile.

    Parameters
    ----------
    texture : Texture
    texels_per_metre : int
        A power of two; the tile is ``TILE_METRES * texels_per_metre`` texels a side.
    seed : int or sequence of int
        Everything random in the tile comes from ``numpy.random.default_rng(seed)``.

    Returns
    -------
    (n, n, 3) uint8
        BGR, ``n = TILE_METRES * texels_per_metre``; row 0 is the top of the tile.
    """
    n = int(round(TILE_METRES * texels_per_metre))
    rng = np.random.default_rng(seed)
    grid = _Grid(n, float(texels_per_metre))
    image = _GENERATORS[texture.kind](texture, rng, grid)
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


class _Grid:
    """Texel coordinates of a tile: ``u`` metres along the columns, ``h`` height of each row."""

    def __init__(self, n: int, tpm: float):
        self.n, self.tpm = n, tpm
        self.u = ((np.arange(n, dtype=np.float32) + 0.5) / tpm)[None, :]
        self.h = ((n - np.arange(n, dtype=np.float32) - 0.5) / tpm)[:, None]

    def texels(self, metres: float) -> int:
        """The number of texels in a length."""
        return int(round(metres * self.tpm))

    def row(self, height: float) -> int:
        """The image row of a height above the floor."""
        return self.n - self.texels(height)

    def fit(self, period: float) -> float:
        """The period nearest ``period`` that divides the tile, at least two texels."""
        count = max(1, int(round(TILE_METRES / period)))
        count = min(count, self.n // 2)
        return TILE_METRES / count


def _noise(rng, grid: _Grid, *, largest: float, slope: float = 1.0, stretch: float = 1.0) -> np.ndarray:
    """Periodic noise of unit deviation with a 1/f**slope spectrum, fading above ``largest`` metres.

    ``stretch`` > 1 elongates the grain along the columns (wood). Drawn
    straight in the frequency domain: random complex coefficients shaped by
    the spectrum, one inverse FFT.
    """
    amplitude = _spectrum(grid.n, grid.tpm, largest, slope, stretch)
    coefficients = np.empty(amplitude.shape, np.complex64)
    coefficients.real = rng.standard_normal(amplitude.shape, np.float32) * amplitude
    coefficients.imag = rng.standard_normal(amplitude.shape, np.float32) * amplitude
    field = sfft.irfft2(coefficients, s=(grid.n, grid.n), overwrite_x=True)
    return field / (field.std() + np.float32(1e-12))


@functools.lru_cache(maxsize=64)
def _spectrum(n: int, tpm: float, largest: float, slope: float, stretch: float) -> np.ndarray:
    fx = (sfft.rfftfreq(n, d=1.0 / tpm)[None, :] * stretch).astype(np.float32)
    fy = sfft.fftfreq(n, d=1.0 / tpm)[:, None].astype(np.float32)
    f = np.sqrt(fx * fx + fy * fy)
    f0 = np.float32(1.0 / largest)
    safe = np.maximum(f, f0 * np.float32(1e-3))
    amplitude = safe ** np.float32(-slope) * (np.float32(1.0) - np.exp(-(safe / f0) ** 2))
    amplitude[0, 0] = 0.0
    amplitude.setflags(write=False)
    return amplitude


def _smooth_step(distance: np.ndarray, width: float) -> np.ndarray:
    """0 at ``distance <= -width/2``, 1 at ``>= width/2``: an edge one texel soft."""
    return np.clip(distance / width + 0.5, 0.0, 1.0)


def _colour(c) -> np.ndarray:
    return np.asarray(c, np.float32)[None, None, :]


def _natural(t: Texture, rng, g: _Grid) -> np.ndarray:
    blotches = _noise(rng, g, largest=t.scale, slope=1.6)
    grain = _noise(rng, g, largest=t.scale / 8, slope=0.8)
    hue = _noise(rng, g, largest=t.scale, slope=1.6)
    pores = _noise(rng, g, largest=0.02, slope=0.5) > 2.3
    amp = np.float32(55.0 * t.contrast)
    lum = amp * (np.float32(0.55) * blotches + np.float32(0.6) * grain) - np.float32(10 + 30 * t.contrast) * pores
    # The hue drifts a little across the surface: toward blue on one side, toward red on the other.
    tint = np.float32(0.1) * amp * hue
    image = np.repeat((_colour(t.colour)[0, 0] * np.ones(1, np.float32))[None, None, :], 1, axis=0)
    image = image + lum[..., None]
    image[..., 0] += tint
    image[..., 2] -= tint
    return image


def _wood(t: Texture, rng, g: _Grid) -> np.ndarray:
    width = g.fit(t.scale)
    grain = _noise(rng, g, largest=0.5, slope=1.2, stretch=10.0)
    row = np.floor(g.h / width).astype(np.int32) % g.n
    count = int(round(TILE_METRES / width))
    shift = rng.uniform(-1, 1, count + 1).astype(np.float32)
    ends = rng.uniform(0, TILE_METRES, count + 1).astype(np.float32)
    plank = (row % count)
    tone = shift[plank]
    px = 1.0 / g.tpm
    along = np.mod(g.h, width)
    seam = 1.0 - _smooth_step(np.minimum(along, width - along) - 0.0015, px)
    end_distance = np.abs(np.mod(g.u - ends[plank] + TILE_METRES / 2, TILE_METRES / 2) - TILE_METRES / 4)
    butt = 1.0 - _smooth_step(TILE_METRES / 4 - end_distance - 0.0015, px)
    amp = 45.0 * t.contrast
    lum = amp * (0.6 * grain + 0.5 * tone) - (20 + 60 * t.contrast) * np.maximum(seam, butt)
    return _colour(t.colour) + lum[..., None]


def _flat(t: Texture, rng, g: _Grid) -> np.ndarray:
    fine = _noise(rng, g, largest=0.03, slope=0.3)
    broad = _noise(rng, g, largest=TILE_METRES / 2, slope=2.0)
    lum = (0.4 + 2.5 * t.contrast) * fine + (0.5 + 2.0 * t.contrast) * broad
    return _colour(t.colour) + lum[..., None]


def _stripes(t: Texture, rng, g: _Grid) -> np.ndarray:
    period = g.fit(t.scale)
    phase = np.sin(2 * np.pi * g.u / period)
    wave = 0.5 + 0.5 * np.tanh(4.0 * phase)
    dark = _colour(t.colour) * (1.0 - 0.75 * t.contrast)
    light = _colour(t.colour)
    wave = np.broadcast_to(wave, (g.n, g.n))[..., None]
    return dark + (light - dark) * wave + 1.5 * _noise(rng, g, largest=0.2)[..., None]


def _cells(t: Texture, rng, g: _Grid, width: float, height: float, offset_rows: bool):
    """Per-cell index, distance to the nearest cell edge (metres) and cell count, for tiles and bricks."""
    width, height = np.float32(width), np.float32(height)
    rows = np.floor(g.h / height)
    shift = (rows % 2 == 1) * (width / 2) if offset_rows else np.float32(0)
    u = g.u + shift
    cols = np.floor(u / width)
    du = u - cols * width
    dv = g.h - rows * height
    edge = np.minimum(np.minimum(du, width - du), np.minimum(dv, height - dv))
    ncols = int(round(TILE_METRES / float(width)))
    nrows = int(round(TILE_METRES / float(height)))
    index = (rows.astype(np.int32) % nrows) * ncols + (cols.astype(np.int32) % ncols)
    return index, edge, ncols * nrows


def _tiles(t: Texture, rng, g: _Grid) -> np.ndarray:
    side = g.fit(t.scale)
    index, edge, count = _cells(t, rng, g, side, side, offset_rows=False)
    tone = rng.normal(0, 1, count).astype(np.float32)[index]
    grout = 1.0 - _smooth_step(edge - max(0.004, 0.03 * side), 1.0 / g.tpm)
    noise = _noise(rng, g, largest=0.3 * side)
    lum = t.contrast * (8.0 * tone + 6.0 * noise) - (15 + 70 * t.contrast) * grout
    return _colour(t.colour) + lum[..., None]


def _bricks(t: Texture, rng, g: _Grid) -> np.ndarray:
    width = g.fit(t.scale)
    height = g.fit(width / 3)
    index, edge, count = _cells(t, rng, g, width, height, offset_rows=True)
    tone = rng.normal(0, 1, (count, 3)).astype(np.float32)
    # One shade per brick, a slight tint per brick, grain across all of them.
    tone = np.float32(t.contrast) * (np.float32(18.0) * tone[:, :1] + np.float32(6.0) * tone) + _colour(t.colour)[0]
    brick = tone[index] + (np.float32(10.0 * t.contrast) * _noise(rng, g, largest=0.1))[..., None]
    mortar = np.float32(np.mean(t.colour) * 0.6 + 90)
    m = (1.0 - _smooth_step(edge - np.float32(0.006), np.float32(1.0 / g.tpm)))[..., None]
    return brick + (mortar - brick) * m


def _shelving(t: Texture, rng, g: _Grid) -> np.ndarray:
    n, tpm = g.n, g.tpm
    image = np.empty((n, n, 3), np.float32)
    image[:] = _colour(t.colour) * 0.35 + 10  # the shadowed back of the shelves
    px, row = g.texels, g.row
    levels = np.arange(0.1, 2.3, rng.uniform(0.33, 0.45))
    spread = 40 + 100 * t.contrast
    for bottom, top in zip(levels[:-1], levels[1:]):
        u = 0.0
        while u < TILE_METRES:
            wide = rng.random() < 0.25
            w = rng.uniform(0.15, 0.4) if wide else rng.uniform(0.015, 0.07)
            w = min(w, TILE_METRES - u)
            h = (top - bottom - 0.03) * rng.uniform(0.55, 0.95)
            colour = np.clip(rng.normal(120, spread / 2, 3), 10, 245)
            x0, x1 = px(u), max(px(u + w) - 1, px(u) + 1)
            cv2.rectangle(image, (x0, row(bottom + h)), (x1 - 1, row(bottom) - 1), colour.tolist(), -1)
            u += w + rng.uniform(0, 0.01)
        board = np.asarray(t.colour, np.float32) * 0.9 + 20
        cv2.rectangle(image, (0, row(bottom)), (n - 1, row(bottom - 0.025)), board.tolist(), -1)
    upright = g.fit(t.scale)
    posts = np.abs(np.mod(g.u + upright / 2, upright) - upright / 2)
    post = (1.0 - _smooth_step(posts - 0.025, 1.0 / tpm))[0]
    frame_colour = (np.asarray(t.colour, np.float32) * 0.8)[None, None, :]
    image = image * (1 - post[None, :, None]) + frame_colour * post[None, :, None]
    above = g.h[:, 0] > levels[-1]
    image[above] = _flat(Texture("flat", t.colour, 0.3, 1.0), rng, g)[above]
    return image + 3.0 * _noise(rng, g, largest=0.05)[..., None]


def _posters(t: Texture, rng, g: _Grid) -> np.ndarray:
    n = g.n
    image = _flat(Texture("flat", t.colour, 0.3, 1.0), rng, g)
    px, row = g.texels, g.row
    taken: list[tuple[float, float]] = []
    base = np.asarray(t.colour, np.float32)
    # A door now and then: a tall dark panel with a frame, standing on the floor.
    if rng.random() < 0.6:
        u0 = rng.uniform(0.1, TILE_METRES - 1.1)
        taken.append((u0 - 0.1, u0 + 1.0))
        frame = np.clip(base * 0.6, 0, 255)
        door = np.clip(rng.normal(base.mean() * (1 - 0.6 * t.contrast), 20, 3), 10, 240)
        cv2.rectangle(image, (px(u0 - 0.06), row(2.1)), (px(u0 + 0.96), n - 1), frame.tolist(), -1)
        cv2.rectangle(image, (px(u0), row(2.05)), (px(u0 + 0.9), n - 1), door.tolist(), -1)
        cv2.circle(image, (px(u0 + 0.8), row(1.0)), max(1, px(0.025)), (40, 40, 40), -1)
    for _ in range(int(2 + 4 * rng.random())):
        w = g.fit(1.0) * rng.uniform(0.3, 1.1) * t.scale / 0.5
        w = float(np.clip(w, 0.2, 1.6))
        h = float(np.clip(w * rng.uniform(0.7, 1.5), 0.2, 1.4))
        for _attempt in range(10):
            u0 = rng.uniform(0.05, TILE_METRES - w - 0.05)
            if all(u0 + w < a or u0 > b for a, b in taken):
                break
        else:
            continue
        taken.append((u0 - 0.1, u0 + w + 0.1))
        v0 = rng.uniform(0.9, 2.4 - h * 0.5)
        image = _poster(image, rng, g, u0, v0, w, h, t.contrast)
    skirting = np.clip(base * (1 - 0.5 * t.contrast), 0, 255)
    cv2.rectangle(image, (0, row(0.1)), (n - 1, n - 1), skirting.tolist(), -1)
    return image


def _poster(image, rng, g: _Grid, u0, v0, w, h, contrast) -> np.ndarray:
    """One framed picture or notice with its own content, at ``u0`` along the wall, ``v0`` above the floor."""
    n, tpm = g.n, g.tpm
    x0, x1 = int(u0 * tpm), int((u0 + w) * tpm)
    y0, y1 = n - int((v0 + h) * tpm), n - int(v0 * tpm)
    x1, y0 = min(x1, n - 1), max(y0, 0)
    if x1 - x0 < 4 or y1 - y0 < 4:
        return image
    patch_rng = np.random.default_rng(rng.integers(2**32))
    size = 1 << int(np.ceil(np.log2(max(x1 - x0, y1 - y0))))
    sub = _Grid(size, tpm)
    style = patch_rng.integers(3)
    if style == 0:    # a photograph: rich natural content, saturated
        content = _natural(Texture("natural", tuple(int(c) for c in patch_rng.integers(40, 215, 3)), 1.0,
                                   max(0.05, w / 2)), patch_rng, sub)
    elif style == 1:  # a notice: lines of dark "text" on white
        content = np.full((size, size, 3), 235.0, np.float32)
        line = max(2, int(0.025 * tpm))
        for y in range(line * 2, y1 - y0 - line, line * 2):
            x = line * 2
            while x < x1 - x0 - line * 2:
                word = int(patch_rng.integers(line * 2, line * 8))
                cv2.rectangle(content, (x, y), (min(x + word, x1 - x0 - line * 2), y + line - 1), (40, 40, 40), -1)
                x += word + line
    else:             # a graphic: bold bands and blocks of colour
        content = np.empty((size, size, 3), np.float32)
        content[:] = patch_rng.integers(30, 225, 3)
        for _ in range(5):
            xa, xb = sorted(patch_rng.integers(0, x1 - x0, 2))
            ya, yb = sorted(patch_rng.integers(0, y1 - y0, 2))
            colour = patch_rng.integers(20, 235, 3).tolist()
            cv2.rectangle(content, (int(xa), int(ya)), (int(xb), int(yb)), colour, -1)
    region = image[y0:y1, x0:x1]
    mean = region.mean(axis=(0, 1), keepdims=True)
    patch = content[: y1 - y0, : x1 - x0]
    region[:] = mean + (patch - mean) * (0.25 + 0.75 * contrast)
    edge = max(1, int(0.02 * tpm))
    cv2.rectangle(image, (x0, y0), (x1 - 1, y1 - 1), (30, 30, 30), edge)
    return image


_GENERATORS = {
    "natural": _natural, "wood": _wood, "flat": _flat, "stripes": _stripes,
    "tiles": _tiles, "bricks": _bricks, "shelving": _shelving, "posters": _posters,
}
