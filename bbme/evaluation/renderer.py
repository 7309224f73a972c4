"""Rendering a scene: one ray per pixel through the room, walkers composited nearest last, then the sensor.

The per-pixel work is a pure function of the pixel's ray, so rendering a few
pixels (the ground truth's pass over the walkers' outlines) gives exactly the
values the whole frame has there; the truth boxes are read from the same
object ids the frame is drawn with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .camera import CameraPath, focal_length, pixel_rays, project
from .lighting import LIGHT_MAP_METRES, flicker_gain, lamp_positions, light_map
from .room import SURFACES, room_surfaces, trace
from .sampling import Atlas, mip_levels, remap_points
from .scene_spec import walker_path
from .textures import TILE_METRES, build_texture
from .walkers import FIGURE_HALF_WIDTH, FIGURE_TOP, Figure

__all__ = ["RenderedFrame", "World"]

# Seed streams: each random thing in a scene draws from its own generator.
STREAM_TEXTURE, STREAM_WALKER, STREAM_CAMERA, STREAM_FLICKER, STREAM_NOISE = 1, 2, 3, 4, 5

# Exposure of the blurred frame, sampled at this many instants.
BLUR_SAMPLES = 3

# Light on prop faces: tops catch the ceiling lamps, sides less.
_PROP_LIGHT = (0.85, 0.85, 1.1, 0.95, 0.95)


@dataclass
class RenderedFrame:
    """One rendered frame.

    Attributes
    ----------
    image : (H, W, 3) uint8
        BGR, after lighting, noise and compression.
    object_ids : (H, W) int16
        ``k + 1`` where walker ``k`` is the nearest thing seen (it covers at
        least half the pixel), 0 elsewhere.
    depth : (H, W) float32
        Distance along the optical axis to what the pixel sees, metres.
    """

    image: np.ndarray
    object_ids: np.ndarray
    depth: np.ndarray


def texels_per_metre(focal: float) -> int:
    """Texture resolution: about one texel per pixel at 1.2 m, a power of two (32..256).

    256 (a 1024-texel tile) keeps building a scene to about a second; closer
    surfaces in larger frames are magnified, a little soft, as through a webcam's lens.
    """
    return int(2 ** np.clip(math.floor(math.log2(focal / 1.2)), 5, 8))


class World:
    """Everything about a scene that does not change from frame to frame, built once per spec."""

    def __init__(self, spec):
        self.spec = spec
        cam, room = spec.camera, spec.room
        self.width, self.height = spec.width, spec.height
        self.focal = focal_length(spec.width, cam.hfov)
        self.rays = pixel_rays(spec.width, spec.height, self.focal)
        tpm = texels_per_metre(self.focal)
        self.surfaces = room_surfaces(room)
        # Texture i of the atlas: the six room surfaces, then one per prop (all its faces share it).
        tiles = [build_texture(t, texels_per_metre=tpm, seed=[spec.seed, STREAM_TEXTURE, i])
                 for i, t in enumerate(list(room.textures()) + [p.texture for p in room.props])]
        self.atlas = Atlas([mip_levels(tile) for tile in tiles], [tpm] * len(tiles), wrap=True)
        self.lamps = lamp_positions(room, spec.lighting)
        maps = [light_map(room, i, self.lamps, spec.lighting) for i in range(6)]
        self.light_atlas = Atlas([[m] for m, _ in maps], [1.0 / LIGHT_MAP_METRES] * 6, wrap=False)
        self.light_origin = np.array([origin for _, origin in maps], np.float32)
        self._tables()
        walls = [self.atlas.mean_colour(i) for i in (0, 1, 4, 5)]
        reference = np.mean(walls, axis=0) * spec.lighting.exposure
        self.paths, self.figures = [], []
        for k, walker in enumerate(spec.walkers):
            rng = np.random.default_rng([spec.seed, STREAM_WALKER, k])
            self.paths.append(walker_path(spec, k, phase=float(rng.uniform(0, 2 * math.pi))))
            self.figures.append(Figure(walker, reference=reference, seed=[spec.seed, STREAM_WALKER, k, 1]))
        followed = [k for k, w in enumerate(spec.walkers) if w.path == "followed"]
        target = self.paths[followed[0]].positions if followed else None
        self.camera = CameraPath(cam, frames=spec.frames, fps=spec.fps, focal=self.focal, width=spec.width,
                                 seed=[spec.seed, STREAM_CAMERA], target=target)
        frame_times = np.arange(spec.frames) / spec.fps
        self.gains = flicker_gain(spec.lighting, frame_times, np.random.default_rng([spec.seed, STREAM_FLICKER]))
        radius2 = self.rays[0] ** 2 + self.rays[1] ** 2
        self.vignette = (1.0 - cam.vignetting * radius2 / radius2.max()).astype(np.float32)

    def _tables(self) -> None:
        """Per-surface look-up tables, so a frame's surfaces are shaded in one pass."""
        surfaces = self.surfaces
        self.s_axis = np.array([s.axis for s in surfaces], np.int8)
        self.s_along = np.array([s.along for s in surfaces], np.int8)
        self.s_vertical = np.array([s.vertical for s in surfaces], bool)
        self.s_texture = np.array([i if i < 6 else 6 + s.prop for i, s in enumerate(surfaces)], np.int32)
        self.s_light = np.array([1.0] * 6 + [_PROP_LIGHT[(i - 6) % 5] for i in range(6, len(surfaces))],
                                np.float32)

    # -- geometry -------------------------------------------------------------------------------------

    def time(self, index: float) -> float:
        return index / self.spec.fps

    def world_rays(self, rot: np.ndarray, pix: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ray directions in the world for the pixels ``pix`` (flat indices; ``None`` for all)."""
        cx, cy, cz = (self.rays[i] if pix is None else self.rays[i][pix] for i in range(3))
        r = rot.astype(np.float32)
        # Written out rather than a matrix product, so every pixel's value is the same whichever pixels are asked.
        return (r[0, 0] * cx + r[0, 1] * cy + r[0, 2] * cz,
                r[1, 0] * cx + r[1, 1] * cy + r[1, 2] * cz,
                r[2, 0] * cx + r[2, 1] * cy + r[2, 2] * cz)

    def rect(self, corners: np.ndarray, origin: np.ndarray, rot: np.ndarray) -> tuple[int, int, int, int] | None:
        """Pixel rectangle (x0, y0, x1, y1) holding the projection of ``corners``; None when all are behind."""
        x, y, depth = project(corners, origin, rot, self.focal, self.width, self.height)
        if (depth <= 0.01).all():
            return None
        if (depth <= 0.01).any():
            return 0, 0, self.width, self.height
        x0, x1 = max(int(math.floor(x.min())) - 1, 0), min(int(math.ceil(x.max())) + 1, self.width)
        y0, y1 = max(int(math.floor(y.min())) - 1, 0), min(int(math.ceil(y.max())) + 1, self.height)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def in_rect(self, rect, pix: np.ndarray | None) -> np.ndarray:
        """Flat indices of the pixels of ``pix`` (``None``: all) inside ``rect``."""
        x0, y0, x1, y1 = rect
        if pix is None:
            cols = np.arange(x0, x1)
            return (np.arange(y0, y1)[:, None] * self.width + cols[None, :]).ravel()
        rows, cols = pix // self.width, pix % self.width
        return pix[(rows >= y0) & (rows < y1) & (cols >= x0) & (cols < x1)]

    def trace(self, origin: np.ndarray, rot: np.ndarray, pix: np.ndarray | None):
        """Nearest room surface or prop for the pixels ``pix``: rays, t and surface index."""
        rays = self.world_rays(rot, pix)
        masks = []
        for prop in self.spec.room.props:
            lo, hi = prop.low, prop.high
            corners = np.array([(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
            rect = self.rect(corners, origin, rot)
            if rect is None:
                masks.append(np.zeros(rays[0].shape[0], bool))
                continue
            x0, y0, x1, y1 = rect
            if pix is None:
                mask = np.zeros((self.height, self.width), bool)
                mask[y0:y1, x0:x1] = True
                masks.append(mask.ravel())
            else:
                rows, cols = pix // self.width, pix % self.width
                masks.append((rows >= y0) & (rows < y1) & (cols >= x0) & (cols < x1))
        t, surface = trace(self.spec.room, origin, rays, masks)
        return rays, t, surface

    # -- walkers ---------------------------------------------------------------------------------------

    def walker_layout(self, time: float, origin: np.ndarray, rot: np.ndarray):
        """Per walker, far to near: (k, foot, to_camera, right, distance, rect) for those that may be seen."""
        out = []
        for k, path in enumerate(self.paths):
            if not path.walker.visible:
                continue
            foot = path.positions(time)[0]
            to_camera = np.array([origin[0] - foot[0], origin[2] - foot[1]])
            distance = float(np.linalg.norm(to_camera))
            if distance < 1e-6:
                continue
            to_camera /= distance
            right = np.array([-to_camera[1], to_camera[0]])
            h = self.figures[k].height
            half = FIGURE_HALF_WIDTH * h
            corners = np.array([(foot[0] + side * half * right[0], y, foot[1] + side * half * right[1])
                                for side in (-1, 1) for y in (0.0, FIGURE_TOP * h)])
            rect = self.rect(corners, origin, rot)
            if rect is not None:
                out.append((k, foot, to_camera, right, distance, rect))
        out.sort(key=lambda item: -item[4])
        return out

    def walker_pass(self, time: float, origin: np.ndarray, rot: np.ndarray, pix: np.ndarray | None,
                    t_flat: np.ndarray, ids_flat: np.ndarray, radiance: np.ndarray | None) -> None:
        """Composite the walkers over the traced surfaces, in place.

        ``t_flat``, ``ids_flat`` and ``radiance`` are whole-frame flat arrays;
        only pixels of ``pix`` (``None``: all) inside each walker's outline are
        touched. ``radiance`` None computes ids and depth only.
        """
        for k, foot, to_camera, right, distance, rect in self.walker_layout(time, origin, rot):
            figure, path = self.figures[k], self.paths[k]
            idx = self.in_rect(rect, pix)
            if idx.size == 0:
                continue
            dx, dy, dz = self.world_rays(rot, idx)
            nx, nz = np.float32(to_camera[0]), np.float32(to_camera[1])
            denominator = dx * nx + dz * nz
            with np.errstate(divide="ignore", invalid="ignore"):
                # The billboard: the vertical plane through the feet, facing the camera.
                offset = (foot[0] - origin[0]) * to_camera[0] + (foot[1] - origin[2]) * to_camera[1]
                tw = np.float32(offset) / denominator
            ahead = np.isfinite(tw) & (tw > 0) & (tw < t_flat[idx])
            if not ahead.any():
                continue
            idx, tw, dx, dy, dz = idx[ahead], tw[ahead], dx[ahead], dy[ahead], dz[ahead]
            hx = np.float32(origin[0] - foot[0]) + tw * dx
            hz = np.float32(origin[2] - foot[1]) + tw * dz
            s = hx * np.float32(right[0]) + hz * np.float32(right[1])
            h = np.float32(origin[1]) + tw * dy
            ppm = float(np.clip(2.0 * self.focal / max(distance, 0.3), 8.0, 800.0))
            parts = figure.draw(path.phase(time), path.heading, right, to_camera, ppm)
            col = (s + np.float32(FIGURE_HALF_WIDTH * figure.height)) * np.float32(ppm) - np.float32(0.5)
            row = (np.float32(FIGURE_TOP * figure.height) - h) * np.float32(ppm) - np.float32(0.5)
            coverage = ((parts > 0) * 255).astype(np.uint8)
            alpha = remap_points(np.pad(coverage, 1), col + 1, row + 1)
            inside = alpha > 0
            if not inside.any():
                continue
            solid = alpha >= 127.5
            hit = idx[solid]
            ids_flat[hit] = k + 1
            t_flat[hit] = tw[solid]
            if radiance is None:
                continue
            sel = np.nonzero(inside)[0]
            grown = cv2.dilate(parts, np.ones((3, 3), np.uint8))
            code = remap_nearest(grown, col[sel], row[sel])
            colour = figure.textures.sample((code & 7).astype(np.int32), s[sel], h[sel], tw[sel])
            shade = np.float32(0.8) + np.float32(0.2 / figure.height) * h[sel]
            shade = np.where(code & 8, shade * np.float32(0.85), shade)
            a = (alpha[sel] / np.float32(255.0))[:, None]
            target = idx[sel]
            radiance[target] = radiance[target] * (1 - a) + colour * shade[:, None] * a

    # -- surfaces --------------------------------------------------------------------------------------

    def shade(self, time: float, origin: np.ndarray, rays, t: np.ndarray, surface: np.ndarray) -> np.ndarray:
        """(N, 3) float32 radiance of the traced surfaces."""
        o = origin.astype(np.float32)
        dx, dy, dz = rays
        px, py, pz = o[0] + t * dx, o[1] + t * dy, o[2] + t * dz
        along = self.s_along[surface]
        axis = self.s_axis[surface]
        vertical = self.s_vertical[surface]
        a = np.where(along == 0, px, pz)                # along the wall, or x on horizontal surfaces
        b = np.where(vertical, py, pz)                  # height on walls, z on horizontal surfaces
        normal_part = np.where(axis == 0, dx, np.where(axis == 1, dy, dz))
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        cosine = np.abs(normal_part) / length
        # A pixel's footprint: t across the ray (rays are in pixel units), stretched on oblique surfaces.
        footprint = t / np.sqrt(np.maximum(cosine, np.float32(0.02)))
        v = np.where(vertical, np.float32(TILE_METRES) - b, b)
        colour = self.atlas.sample(self.s_texture[surface], a, v, footprint)
        light = self.s_light[surface]
        room = np.nonzero(surface < 6)[0]
        if room.size:
            which = surface[room].astype(np.int32)
            origin_ab = self.light_origin[which]
            light[room] = self.light_atlas.sample(which, a[room] - origin_ab[:, 0], b[room] - origin_ab[:, 1])
        colour *= light[:, None]
        for spot in self.spec.lighting.spots:
            idx = np.nonzero(surface == SURFACES.index(spot.surface))[0]
            if idx.size:
                ca, cb = spot.centre(time)
                r2 = (a[idx] - np.float32(ca)) ** 2 + (b[idx] - np.float32(cb)) ** 2
                colour[idx] += (np.float32(spot.strength) * np.exp(-r2 / np.float32(2 * spot.radius ** 2)))[:, None]
        floor = np.nonzero(surface == SURFACES.index("floor"))[0] if (
            self.spec.lighting.gloss > 0 or self.spec.lighting.shadows > 0) else ()
        if len(floor) and self.spec.lighting.shadows > 0:
            colour[floor] *= self._shadows(time, px[floor], pz[floor])[:, None]
        if len(floor) and self.spec.lighting.gloss > 0:
            colour[floor] += self._gloss((px[floor], py[floor], pz[floor]), (dx[floor], dy[floor], dz[floor]),
                                         length[floor])[:, None]
        return colour

    def _shadows(self, time: float, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """Light left on floor points under the walkers' soft round contact shadows."""
        strength = np.float32(self.spec.lighting.shadows)
        light = np.ones(x.shape, np.float32)
        for path, figure in zip(self.paths, self.figures):
            if not path.walker.visible:
                continue
            fx, fz = path.positions(time)[0]
            sigma = 0.15 * figure.height
            d2 = (x - np.float32(fx)) ** 2 + (z - np.float32(fz)) ** 2
            near = np.nonzero(d2 < np.float32(9 * sigma * sigma))[0]
            light[near] *= 1 - strength * np.exp(-d2[near] / np.float32(2 * sigma * sigma))
        return light

    def _gloss(self, points, d, length) -> np.ndarray:
        """Lamp reflections on the floor: a Phong lobe about each ray's mirror direction."""
        light = self.spec.lighting
        width2 = np.float32(light.gloss_width ** 2)
        rx, ry, rz = d[0] / length, -d[1] / length, d[2] / length  # the ray mirrored in the floor
        total = np.zeros(points[0].shape, np.float32)
        for lamp in self.lamps:
            lx, ly, lz = (np.float32(lamp[i]) - points[i] for i in range(3))
            dist = np.sqrt(lx * lx + ly * ly + lz * lz)
            cosine = (rx * lx + ry * ly + rz * lz) / dist
            near = cosine > 1 - 12 * width2
            if near.any():
                total[near] += np.float32(light.gloss) * np.exp((cosine[near] - 1) / width2)
        return total

    # -- frames ----------------------------------------------------------------------------------------

    def radiance(self, time: float):
        """Linear radiance (H*W, 3), object ids (H*W,) and ray parameter t (H*W,) at ``time`` seconds."""
        origin, rot = self.camera.pose(time)
        rays, t, surface = self.trace(origin, rot, None)
        radiance = self.shade(time, origin, rays, t, surface)
        ids = np.zeros(t.shape[0], np.int16)
        self.walker_pass(time, origin, rot, None, t, ids, radiance)
        return radiance, ids, t

    def render(self, index: int) -> RenderedFrame:
        """Frame ``index``: the image through the sensor, with the object ids and depth of its centre instant."""
        spec = self.spec
        centre = self.time(index)
        radiance, ids, t = self.radiance(centre)
        if spec.motion_blur > 0:
            exposure = spec.motion_blur / spec.fps
            total = radiance.copy()
            for j in range(BLUR_SAMPLES):
                offset = (j / (BLUR_SAMPLES - 1) - 0.5) * exposure
                if abs(offset) > 1e-12:
                    total += self.radiance(centre + offset)[0]
            radiance = total / np.float32(BLUR_SAMPLES)
        gain = np.float32(self.gains[index] * spec.lighting.exposure)
        radiance *= (self.vignette * gain)[:, None]
        image = radiance.reshape(self.height, self.width, 3)
        if spec.lens_blur > 0:
            image = cv2.GaussianBlur(image, (0, 0), spec.lens_blur, borderType=cv2.BORDER_REPLICATE)
        if spec.noise > 0:
            rng = np.random.default_rng([spec.seed, STREAM_NOISE, index])
            image += rng.standard_normal(image.shape, np.float32) * np.float32(spec.noise)
        frame = np.clip(image + 0.5, 0, 255).astype(np.uint8)
        if spec.jpeg_quality is not None:
            _, data = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, int(spec.jpeg_quality)])
            frame = cv2.imdecode(data, cv2.IMREAD_COLOR)
        depth = (t * np.float32(self.focal)).reshape(self.height, self.width)
        return RenderedFrame(frame, ids.reshape(self.height, self.width), depth)

    def object_ids(self, index: int) -> np.ndarray:
        """(H, W) int16: the object ids of frame ``index``, traced only where a walker may be."""
        time = self.time(index)
        origin, rot = self.camera.pose(time)
        layout = self.walker_layout(time, origin, rot)
        ids = np.zeros(self.height * self.width, np.int16)
        if not layout:
            return ids.reshape(self.height, self.width)
        mask = np.zeros((self.height, self.width), bool)
        for *_, rect in layout:
            x0, y0, x1, y1 = rect
            mask[y0:y1, x0:x1] = True
        pix = np.nonzero(mask.ravel())[0]
        t_full = np.full(self.height * self.width, np.inf, np.float32)
        _, t, _ = self.trace(origin, rot, pix)
        t_full[pix] = t
        self.walker_pass(time, origin, rot, pix, t_full, ids, None)
        return ids.reshape(self.height, self.width)


def remap_nearest(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Nearest-texel samples of a uint8 image (0 outside it)."""
    cols = np.rint(x).astype(np.int64)
    rows = np.rint(y).astype(np.int64)
    inside = (cols >= 0) & (cols < image.shape[1]) & (rows >= 0) & (rows < image.shape[0])
    out = np.zeros(x.shape[0], image.dtype)
    out[inside] = image[rows[inside], cols[inside]]
    return out
