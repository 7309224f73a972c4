"""Light in the room: ceiling lamps, their flicker, their reflections in a glossy floor, and sliding light spots.

Lamps hang in rows along the room. Their light on each surface is computed
once per scene into a coarse light map (brighter under a lamp, darker in the
corners), normalised so each surface keeps its texture's average colour. On
top of that, per frame:

* flicker: a global gain ``1 + flicker * sin(2 pi flicker_hz t)`` sampled at
  the frame times (lamps on 50/60 Hz mains flicker at 100/120 Hz; a 30 fps
  camera sees the alias as a few per cent of brightness changing from frame
  to frame), plus a small random part;
* lamp reflections (``gloss``): each lamp mirrored in the floor, a soft
  highlight that moves with the camera as a reflection does, not with the
  floor's texture;
* light spots (:class:`LightSpot`): a bright soft blob sliding over a surface
  on its own (sunlight through a moving door, a torch): not a walker and not
  in the ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .room import SURFACES, Room
from .scene_checks import check_choice, check_number, check_tuple_of

__all__ = ["LightSpot", "Lighting", "lamp_positions", "light_map", "flicker_gain", "LIGHT_MAP_METRES"]

#: Resolution of the light maps (metres per cell).
LIGHT_MAP_METRES = 0.1


def _pair(name: str, value) -> tuple[float, float]:
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise TypeError(f"{name} must be a pair of numbers, got {value!r}")
    return (check_number(f"{name}[0]", value[0], minimum=-100.0, maximum=100.0),
            check_number(f"{name}[1]", value[1], minimum=-100.0, maximum=100.0))


@dataclass(frozen=True)
class LightSpot:
    """A soft bright blob sliding over one of the room's surfaces.

    Parameters
    ----------
    surface : str
        One of the room's :data:`~.room.SURFACES`.
    start : (float, float), metres
        Centre at time 0 in the surface's natural coordinates (along the wall
        and height; ``x`` and ``z`` on the floor and ceiling).
    velocity : (float, float), metres per second
    radius : float, metres
        Gaussian radius (0.05..3).
    strength : float, grey levels
        Added at the centre (0..200).
    """

    surface: str = "left"
    start: tuple = (2.0, 1.2)
    velocity: tuple = (0.6, 0.0)
    radius: float = 0.35
    strength: float = 60.0

    def __post_init__(self) -> None:
        check_choice("light spot surface", self.surface, SURFACES)
        object.__setattr__(self, "start", _pair("light spot start", self.start))
        object.__setattr__(self, "velocity", _pair("light spot velocity", self.velocity))
        object.__setattr__(self, "radius", check_number("light spot radius", self.radius, minimum=0.05, maximum=3.0))
        object.__setattr__(self, "strength", check_number("light spot strength", self.strength, minimum=0.0,
                                                          maximum=200.0))

    def centre(self, time: float) -> tuple[float, float]:
        return self.start[0] + self.velocity[0] * time, self.start[1] + self.velocity[1] * time


@dataclass(frozen=True)
class Lighting:
    """The room's light.

    Parameters
    ----------
    ambient : float
        Share of uniform light; the rest comes from the lamps (0..1; 1 is flat lighting).
    lamp_spacing : float, metres
        Distance between lamps along the room (0.5..20).
    exposure : float
        Overall gain (0.3..2).
    flicker : float
        Amplitude of the lamps' periodic gain (0..0.2; 0.03 is 3 per cent).
    flicker_hz : float
        Frequency of the lamps' brightness (1..1000; 100 or 120 for mains lamps).
    gloss : float, grey levels
        Peak of the lamps' reflections in the floor (0..200; 0 is a matt floor).
    gloss_width : float, radians
        Angular spread of those reflections (0.01..0.5; small is a polished floor).
    spots : tuple of LightSpot
    shadows : float
        Darkening of the floor right under a walker (0..0.8): a soft round
        contact shadow that moves with the walker but is not part of its box.
    """

    ambient: float = 0.55
    lamp_spacing: float = 3.0
    exposure: float = 1.0
    flicker: float = 0.0
    flicker_hz: float = 100.0
    gloss: float = 0.0
    gloss_width: float = 0.06
    spots: tuple = ()
    shadows: float = 0.35

    def __post_init__(self) -> None:
        for name, lo, hi in (("ambient", 0.0, 1.0), ("lamp_spacing", 0.5, 20.0), ("exposure", 0.3, 2.0),
                             ("flicker", 0.0, 0.2), ("flicker_hz", 1.0, 1000.0), ("gloss", 0.0, 200.0),
                             ("gloss_width", 0.01, 0.5), ("shadows", 0.0, 0.8)):
            object.__setattr__(self, name, check_number(f"lighting {name}", getattr(self, name), minimum=lo,
                                                        maximum=hi))
        object.__setattr__(self, "spots", check_tuple_of("lighting spots", self.spots, LightSpot))


def lamp_positions(room: Room, lighting: Lighting) -> np.ndarray:
    """(L, 3) lamp centres just under the ceiling: one row along the room, two in a wide one."""
    count = max(1, int(round((room.ahead + room.behind) / lighting.lamp_spacing)))
    step = (room.ahead + room.behind) / count
    zs = -room.behind + step * (np.arange(count) + 0.5)
    width = room.left + room.right
    centre = (room.right - room.left) / 2
    xs = [centre] if width < 5.0 else [centre - width / 4, centre + width / 4]
    y = room.height - 0.05
    return np.array([(x, y, z) for z in zs for x in xs], np.float64)


def light_map(room: Room, surface_index: int, lamps: np.ndarray, lighting: Lighting
              ) -> tuple[np.ndarray, tuple[float, float]]:
    """The light on one room surface, on a grid of :data:`LIGHT_MAP_METRES` cells.

    Returns
    -------
    light : (rows, cols) float32
        Illumination, 1 on average; rows follow the second natural coordinate,
        columns the first. The ceiling shows the lamps themselves (bright panels).
    origin : (float, float)
        Natural coordinates of cell (0, 0)'s centre.
    """
    low, high = room.low, room.high
    axis, along, second = {0: (0, 2, 1), 1: (0, 2, 1), 2: (1, 0, 2), 3: (1, 0, 2), 4: (2, 0, 1), 5: (2, 0, 1)}[
        surface_index]
    position = low[axis] if surface_index % 2 == 0 else high[axis]
    normal = np.zeros(3)
    normal[axis] = 1.0 if surface_index % 2 == 0 else -1.0
    res = LIGHT_MAP_METRES
    a = np.arange(low[along] + res / 2, high[along] + res, res)
    b = np.arange(low[second] + res / 2, high[second] + res, res)
    aa, bb = np.meshgrid(a, b)
    points = np.zeros(aa.shape + (3,))
    points[..., axis] = position
    points[..., along] = aa
    points[..., second] = bb
    if surface_index == 3:  # the ceiling: evenly lit, with the lamps' own bright panels
        light = np.ones(aa.shape)
        for lamp in lamps:
            panel = (np.abs(aa - lamp[along]) < 0.3) & (np.abs(bb - lamp[second]) < 0.3)
            light[panel] = 2.6
        return light.astype(np.float32), (float(a[0]), float(b[0]))
    energy = np.zeros(aa.shape)
    for lamp in lamps:
        to_lamp = lamp - points
        dist = np.linalg.norm(to_lamp, axis=-1)
        incidence = np.clip((to_lamp @ normal) / dist, 0, None)
        emission = 0.3 + 0.7 * np.clip(-to_lamp[..., 1] / dist, 0, None)
        energy += incidence * emission / (1.0 + (dist / 2.0) ** 2)
    mean = energy.mean()
    lamp_part = energy / mean if mean > 1e-9 else np.ones_like(energy)
    light = lighting.ambient + (1.0 - lighting.ambient) * lamp_part
    return light.astype(np.float32), (float(a[0]), float(b[0]))


def flicker_gain(lighting: Lighting, times: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(N,) global gain at ``times`` seconds: the lamps' sampled flicker and a little randomness."""
    times = np.asarray(times, np.float64)
    if lighting.flicker == 0.0:
        return np.ones_like(times)
    periodic = np.sin(2 * math.pi * lighting.flicker_hz * times + rng.uniform(0, 2 * math.pi))
    return 1.0 + lighting.flicker * (0.8 * periodic + 0.2 * rng.standard_normal(times.shape))
