"""People in the scene: where they walk, and the articulated figure drawn for each frame.

A walker is a flat cut-out (a billboard) standing on the floor and turned to
face the camera, with a 3D skeleton projected onto it: legs swing and knees
bend with the gait, arms swing against the legs, the body bobs, and the
apparent width of the body follows the angle between the walking direction and
the line of sight (a person seen side-on is narrower and shows the stride).
Clothes are textured in the billboard's own coordinates, with a contrast
against the room that can be made low.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import ndimage

from .sampling import Atlas, mip_levels
from .scene_checks import check_bool, check_choice, check_number

__all__ = ["WALKER_PATHS", "CLOTHING", "Walker", "WalkerPath", "Figure", "PART_SKIN", "FIGURE_HALF_WIDTH",
           "FIGURE_TOP"]

#: Path -> what the walker does relative to the camera's starting pose.
WALKER_PATHS = {
    "approaching": "walks toward the camera's starting position (``angle`` turns the heading off-axis)",
    "crossing": "walks across the view, left to right (``direction`` +1) or right to left (-1)",
    "receding": "walks away from the camera",
    "followed": "walks across the view while the ``follow`` camera keeps it centred",
}

#: Shirt patterns.
CLOTHING = ("plain", "stripes", "check", "print")

#: Half the billboard's width and its height, as fractions of the walker's height.
FIGURE_HALF_WIDTH = 0.45
FIGURE_TOP = 1.04

# Part codes drawn into the figure's part image; FAR marks a limb on the far side (darker).
PART_SKIN, PART_SHIRT, PART_TROUSERS, PART_SHOES, PART_HAIR = 1, 2, 3, 4, 5
_FAR = 8


@dataclass(frozen=True)
class Walker:
    """One person walking through the scene.

    Parameters
    ----------
    path : str
        One of :data:`WALKER_PATHS`.
    distance : float, metres
        Start distance ahead of the camera, along its starting heading (0.5..30).
    lateral : float or None, metres
        Start offset to the right of the camera's axis. ``None``: for
        ``crossing`` just outside the field of view on the side it comes from,
        otherwise 0.
    direction : int
        +1 walks to the right, -1 to the left (``crossing``, ``followed``).
    speed : float, metres per second
        Walking speed (0.2..3).
    angle : float, degrees
        Heading turned from the path's nominal direction, positive to the
        right (-60..60): an approaching walker slightly off-axis, a diagonal
        crossing.
    height : float, metres
        Body height (0.8..2.2).
    contrast : float, 0..1
        Difference of the clothes from the room's average colour: their
        luminance differs by ``128 * contrast`` grey levels and their pattern
        has an amplitude of ``4 + 40 * contrast`` levels.
    clothing : str
        Shirt pattern, one of :data:`CLOTHING`.
    visible : bool
        False makes the walker a path only: never drawn, never in the truth.
        A ``follow`` camera following an invisible walker gives a walker-free
        sequence with a follow camera's motion.
    """

    path: str = "crossing"
    distance: float = 4.0
    lateral: float | None = None
    direction: int = 1
    speed: float = 1.2
    angle: float = 0.0
    height: float = 1.75
    contrast: float = 0.5
    clothing: str = "plain"
    visible: bool = True

    def __post_init__(self) -> None:
        check_choice("walker path", self.path, WALKER_PATHS)
        object.__setattr__(self, "distance", check_number("walker distance", self.distance, minimum=0.5, maximum=30.0))
        if self.lateral is not None:
            object.__setattr__(self, "lateral", check_number("walker lateral", self.lateral, minimum=-30.0,
                                                             maximum=30.0))
        if isinstance(self.direction, bool) or not isinstance(self.direction, numbers.Integral) \
                or self.direction not in (1, -1):
            raise ValueError(f"walker direction must be the integer +1 (to the right) or -1 (to the left), "
                             f"got {self.direction!r}")
        object.__setattr__(self, "direction", int(self.direction))
        object.__setattr__(self, "speed", check_number("walker speed", self.speed, minimum=0.2, maximum=3.0))
        object.__setattr__(self, "angle", check_number("walker angle", self.angle, minimum=-60.0, maximum=60.0))
        object.__setattr__(self, "height", check_number("walker height", self.height, minimum=0.8, maximum=2.2))
        object.__setattr__(self, "contrast", check_number("walker contrast", self.contrast, minimum=0.0, maximum=1.0))
        check_choice("walker clothing", self.clothing, CLOTHING)
        object.__setattr__(self, "visible", check_bool("walker visible", self.visible))


class WalkerPath:
    """A walker's floor position ``(x, z)`` and gait phase at any time, in world coordinates.

    Parameters
    ----------
    walker : Walker
    camera_yaw : float, radians
        The camera's starting heading (paths are stated relative to it).
    hfov : float, radians
        The camera's field of view, for crossings that start outside it.
    phase : float, radians
        Gait phase at time 0.
    inside : callable or None
        ``inside(x, z) -> bool``: whether a floor point is inside the room. A
        crossing that would start outside it (the field of view reaches past
        a near wall) starts where its path enters the room instead, as if
        through a doorway.
    """

    def __init__(self, walker: Walker, *, camera_yaw: float, hfov: float, phase: float, inside=None):
        self.walker = walker
        forward = np.array([math.sin(camera_yaw), math.cos(camera_yaw)])
        right = np.array([math.cos(camera_yaw), -math.sin(camera_yaw)])
        lateral = walker.lateral
        if lateral is None:
            if walker.path == "crossing":
                lateral = -walker.direction * (walker.distance * math.tan(hfov / 2) + 0.35 * walker.height)
            else:
                lateral = 0.0
        self.start = forward * walker.distance + right * lateral
        nominal = {"approaching": -forward, "receding": forward}.get(walker.path, right * walker.direction)
        a = math.radians(walker.angle)
        # Turning a floor direction (x, z) to the right by a.
        heading = np.array([nominal[0] * math.cos(a) + nominal[1] * math.sin(a),
                            -nominal[0] * math.sin(a) + nominal[1] * math.cos(a)])
        self.heading = heading / np.linalg.norm(heading)
        self.velocity = self.heading * walker.speed
        if walker.lateral is None and walker.path == "crossing" and inside is not None:
            for step in np.arange(0.0, 60.0, 0.05):
                if inside(*(self.start + step * self.heading)):
                    self.start = self.start + step * self.heading
                    break
        # Longer strides at higher speeds (about 1.4 m a stride at 1.3 m/s for a 1.75 m person).
        self.stride = walker.height * (0.45 + 0.25 * walker.speed)
        self.phase0 = phase

    def positions(self, times) -> np.ndarray:
        """(N, 2) floor positions ``(x, z)`` at ``times`` seconds."""
        times = np.atleast_1d(np.asarray(times, np.float64))
        return self.start[None, :] + times[:, None] * self.velocity[None, :]

    def phase(self, time: float) -> float:
        return self.phase0 + 2 * math.pi * self.walker.speed * time / self.stride


def _garment_colour(rng, reference: np.ndarray, contrast: float) -> np.ndarray:
    """A BGR colour whose luminance differs from ``reference``'s by ``128 * contrast``."""
    weights = np.array([0.114, 0.587, 0.299])
    ref_lum = float(reference @ weights)
    delta = 128.0 * contrast
    options = [lum for lum in (ref_lum + delta, ref_lum - delta) if 12 <= lum <= 243]
    target = options[int(rng.integers(len(options)))] if options else float(np.clip(ref_lum + delta, 12, 243))
    # A random hue at a random saturation, then shifted to the target luminance.
    hue = rng.uniform(0, 2 * np.pi)
    chroma = rng.uniform(0, 70) * np.array([np.cos(hue), np.cos(hue - 2.1), np.cos(hue + 2.1)])
    colour = target + chroma
    colour += target - colour @ weights
    return np.clip(colour, 0, 255)


def _garment_texture(kind: str, colour: np.ndarray, amplitude: float, rng, tpm: int) -> np.ndarray:
    """A 0.5 m tileable cloth texture around ``colour``."""
    n = tpm // 2
    u = (np.arange(n) + 0.5) / tpm
    uu, vv = np.meshgrid(u, u)
    fine = ndimage.gaussian_filter(rng.standard_normal((n, n)).astype(np.float32), 1.0, mode="wrap")
    fine /= fine.std() + 1e-6
    if kind == "stripes":
        count = int(rng.integers(4, 12))
        pattern = np.tanh(3 * np.sin(2 * np.pi * count * vv / 0.5))
    elif kind == "check":
        count = int(rng.integers(3, 7))
        pattern = 0.5 * (np.tanh(3 * np.sin(2 * np.pi * count * uu / 0.5))
                         + np.tanh(3 * np.sin(2 * np.pi * count * vv / 0.5)))
    elif kind == "print":
        blobs = ndimage.gaussian_filter(rng.standard_normal((n, n)).astype(np.float32), n / 24, mode="wrap")
        pattern = np.tanh(2.5 * blobs / (blobs.std() + 1e-6))
    else:
        pattern = np.zeros((n, n), np.float32)
    lum = amplitude * pattern + (0.2 * amplitude + 2.0) * fine
    image = colour[None, None, :] + lum[..., None]
    return np.clip(image + 0.5, 0, 255).astype(np.uint8)


class Figure:
    """A walker's looks (clothes, skin, hair, proportions) and its pose drawn for one frame.

    Parameters
    ----------
    walker : Walker
    reference : (3,) float
        The room's average BGR colour, the background the clothes' contrast is measured against.
    seed : sequence of int
    """

    def __init__(self, walker: Walker, *, reference: np.ndarray, seed):
        rng = np.random.default_rng(seed)
        self.height = walker.height
        # Faster walkers swing their legs wider.
        self.swing = math.radians(min(35.0, 15.0 + 10.0 * walker.speed))
        amplitude = 4.0 + 40.0 * walker.contrast
        shirt = _garment_colour(rng, np.asarray(reference, np.float64), walker.contrast)
        trousers = _garment_colour(rng, np.asarray(reference, np.float64), walker.contrast)
        skin = np.clip(np.array([0.72, 0.82, 1.0]) * rng.uniform(90, 215), 0, 255)
        hair = np.clip(np.full(3, rng.uniform(20, 120)) * np.array([0.8, 0.9, 1.0]), 0, 255)
        shoes = np.full(3, rng.uniform(20, 70))
        tpm = 256
        garments = {
            PART_SKIN: _garment_texture("plain", skin, 4.0, rng, tpm),
            PART_SHIRT: _garment_texture(walker.clothing, shirt, amplitude, rng, tpm),
            PART_TROUSERS: _garment_texture("plain", trousers, amplitude, rng, tpm),
            PART_SHOES: _garment_texture("plain", shoes, 3.0, rng, tpm),
            PART_HAIR: _garment_texture("print", hair, 10.0, rng, tpm),
        }
        # Texture i of the atlas is part code i (0, outside the figure, reads the skin).
        order = [garments[PART_SKIN]] + [garments[code] for code in range(1, 6)]
        self.textures = Atlas([mip_levels(image) for image in order], [tpm] * len(order), wrap=True)
        self.long_sleeves = bool(rng.random() < 0.5)
        self.width_scale = float(rng.uniform(0.9, 1.15))

    def draw(self, phase: float, heading: np.ndarray, right: np.ndarray, to_camera: np.ndarray,
             ppm: float) -> np.ndarray:
        """The part image of the figure at gait ``phase``, on a billboard whose right is ``right``.

        Parameters
        ----------
        phase : float
            Gait phase in radians.
        heading, right, to_camera : (2,) floor unit vectors
            The walking direction, the billboard's right, the direction to the camera.
        ppm : float
            Billboard pixels per metre.

        Returns
        -------
        (rows, cols) uint8
            Part codes (0 outside the figure); row 0 is ``FIGURE_TOP * height``
            above the floor, column 0 is ``FIGURE_HALF_WIDTH * height`` to the
            billboard's left.
        """
        H = self.height
        rows = int(math.ceil(FIGURE_TOP * H * ppm))
        cols = int(math.ceil(2 * FIGURE_HALF_WIDTH * H * ppm))
        image = np.zeros((rows, cols), np.uint8)
        lateral = np.array([heading[1], -heading[0]])  # the walker's right
        fwd_s, lat_s = float(heading @ right), float(lateral @ right)
        right_is_near = float(lateral @ to_camera) > 0
        shift = 4
        scale = float(1 << shift)

        def point(a: float, b: float, h: float) -> tuple[int, int]:
            s = a * fwd_s + b * lat_s
            return (int(round(((s + FIGURE_HALF_WIDTH * H) * ppm - 0.5) * scale)),
                    int(round(((FIGURE_TOP * H - h) * ppm - 0.5) * scale)))

        def limb(p, q, radius, code):
            cv2.line(image, p, q, code, max(1, int(round(2 * radius * ppm))), cv2.LINE_8, shift)

        amp = self.swing
        bob = 0.012 * H * math.cos(2 * phase)
        hip_h = 0.53 * H + bob
        w = self.width_scale
        limbs = []
        for side in (-1, 1):  # -1 left, +1 right
            leg_phase = phase if side < 0 else phase + math.pi
            thigh = amp * math.sin(leg_phase)
            knee_bend = math.radians(5 + 55 * max(0.0, math.cos(leg_phase)) ** 1.5)
            shin = thigh - knee_bend
            b = side * 0.06 * H * w
            hip = (0.0, hip_h)
            knee = (hip[0] + 0.245 * H * math.sin(thigh), hip[1] - 0.245 * H * math.cos(thigh))
            ankle = (knee[0] + 0.245 * H * math.sin(shin), knee[1] - 0.245 * H * math.cos(shin))
            toe = (ankle[0] + 0.12 * H, ankle[1] - 0.01 * H)
            arm = -0.8 * amp * math.sin(leg_phase)
            elbow_bend = math.radians(15 + 20 * max(0.0, math.sin(leg_phase + math.pi)))
            sb = side * 0.135 * H * w
            shoulder = (0.0, 0.81 * H + bob)
            elbow = (shoulder[0] + 0.17 * H * math.sin(arm), shoulder[1] - 0.17 * H * math.cos(arm))
            fore = arm + elbow_bend
            wrist = (elbow[0] + 0.15 * H * math.sin(fore), elbow[1] - 0.15 * H * math.cos(fore))
            far = 0 if (side > 0) == right_is_near else _FAR
            sleeve = PART_SHIRT if self.long_sleeves else PART_SKIN
            limbs.append((side, far, [
                (point(hip[0], b, hip[1]), point(knee[0], b, knee[1]), 0.042 * H * w, PART_TROUSERS),
                (point(knee[0], b, knee[1]), point(ankle[0], b, ankle[1]), 0.035 * H * w, PART_TROUSERS),
                (point(ankle[0], b, ankle[1]), point(toe[0], b, toe[1]), 0.025 * H, PART_SHOES),
                (point(shoulder[0], sb, shoulder[1]), point(elbow[0], sb, elbow[1]), 0.03 * H * w, PART_SHIRT),
                (point(elbow[0], sb, elbow[1]), point(wrist[0], sb, wrist[1]), 0.024 * H * w, sleeve),
                (point(wrist[0], sb, wrist[1]), point(wrist[0] + 0.01 * H, sb, wrist[1] - 0.05 * H),
                 0.022 * H, PART_SKIN),
            ]))
        for side, far, parts in limbs:
            if far:
                for p, q, r, code in parts:
                    limb(p, q, r, code | _FAR)
        # Torso: shoulders to hips, as wide as the body's extent across the line of sight.
        half_front, half_side = 0.12 * H * w, 0.075 * H * w
        top_half = half_front * abs(lat_s) + half_side * abs(fwd_s)
        hip_half = 0.85 * half_front * abs(lat_s) + 1.1 * half_side * abs(fwd_s)
        centre_top, centre_hip = point(0.0, 0.0, 0.83 * H + bob), point(0.0, 0.0, hip_h - 0.04 * H)
        dx_top, dx_hip = int(round(top_half * ppm * scale)), int(round(hip_half * ppm * scale))
        corners = np.array([[centre_top[0] - dx_top, centre_top[1]], [centre_top[0] + dx_top, centre_top[1]],
                            [centre_hip[0] + dx_hip, centre_hip[1]], [centre_hip[0] - dx_hip, centre_hip[1]]],
                           np.int32)
        cv2.fillConvexPoly(image, corners, PART_SHIRT, cv2.LINE_8, shift)
        belt = np.array([corners[3], corners[2], [corners[2][0], corners[2][1] + int(0.08 * H * ppm * scale)],
                         [corners[3][0], corners[3][1] + int(0.08 * H * ppm * scale)]], np.int32)
        cv2.fillConvexPoly(image, belt, PART_TROUSERS, cv2.LINE_8, shift)
        neck_bottom, neck_top = point(0.0, 0.0, 0.82 * H + bob), point(0.01 * H, 0.0, 0.88 * H + bob)
        limb(neck_bottom, neck_top, 0.028 * H, PART_SKIN)
        head = point(0.015 * H, 0.0, 0.925 * H + bob)
        axes = (max(1, int(round((0.05 * abs(lat_s) + 0.06 * abs(fwd_s)) * H * ppm * scale))),
                max(1, int(round(0.068 * H * ppm * scale))))
        cv2.ellipse(image, head, axes, 0, 0, 360, PART_SKIN, -1, cv2.LINE_8, shift)
        # Hair: the top of the head, and the whole back of it when seen from behind.
        facing_away = float(heading @ to_camera) < -0.3
        hair_from, hair_to = (180, 360) if not facing_away else (0, 360)
        cv2.ellipse(image, (head[0], head[1] - int(0.01 * H * ppm * scale)), axes, 0, hair_from, hair_to,
                    PART_HAIR, -1, cv2.LINE_8, shift)
        for side, far, parts in limbs:
            if not far:
                for p, q, r, code in parts:
                    limb(p, q, r, code)
        return image
