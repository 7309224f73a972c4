"""The world: a box-shaped room of textured planes, with box-shaped furniture, and rays traced through it.

The room is axis-aligned with the camera's starting pose (see
:mod:`.camera`): the floor is ``y = 0``, the ceiling ``y = height``, the left
and right walls ``x = -left`` and ``x = right``, the back wall (the one the
camera starts facing) ``z = ahead`` and the front wall ``z = -behind``. Every
ray from inside hits exactly one of the six, so every pixel has a surface.
Props (cabinets, pillars, crates) are boxes standing on the floor; they hide
what is behind them and move with the parallax of their own distance.

Each surface has natural coordinates in metres: along the wall and height for
walls; ``x`` and ``z`` for the floor, the ceiling and prop tops.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .scene_checks import check_number, check_tuple_of
from .textures import TILE_METRES, Texture

__all__ = ["SURFACES", "Prop", "Room", "Surface", "room_surfaces", "trace"]

#: Names of the room's surfaces, in the order of the surface index.
SURFACES = ("left", "right", "floor", "ceiling", "front", "back")


@dataclass(frozen=True)
class Prop:
    """A box standing on the floor: a cabinet, a pillar, a crate, a shelf unit.

    Parameters
    ----------
    x, z : float, metres
        Centre of its footprint.
    width, depth : float, metres
        Extent along ``x`` and ``z`` (0.05..10).
    height : float, metres
        0.05 up to the ceiling.
    texture : Texture
        Of every face.
    """

    x: float
    z: float
    width: float
    depth: float
    height: float
    texture: Texture = field(default_factory=lambda: Texture("natural", (110, 120, 130), 0.4, 0.3))

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", check_number("prop x", self.x, minimum=-50.0, maximum=50.0))
        object.__setattr__(self, "z", check_number("prop z", self.z, minimum=-50.0, maximum=50.0))
        for name in ("width", "depth"):
            object.__setattr__(self, name, check_number(f"prop {name}", getattr(self, name), minimum=0.05,
                                                        maximum=10.0))
        object.__setattr__(self, "height", check_number("prop height", self.height, minimum=0.05,
                                                        maximum=TILE_METRES))
        if not isinstance(self.texture, Texture):
            raise TypeError(f"prop texture must be a Texture, got {type(self.texture).__name__}")

    @property
    def low(self) -> np.ndarray:
        return np.array([self.x - self.width / 2, 0.0, self.z - self.depth / 2])

    @property
    def high(self) -> np.ndarray:
        return np.array([self.x + self.width / 2, self.height, self.z + self.depth / 2])


def _default(kind, colour, contrast, scale):
    return field(default_factory=lambda: Texture(kind, colour, contrast, scale))


@dataclass(frozen=True)
class Room:
    """Where the robot drives: distances of the walls from its starting position, textures, furniture.

    Parameters
    ----------
    left, right : float, metres
        Distance from the camera's start to the left and right walls (0.5..30).
    ahead, behind : float, metres
        Distance to the back wall in front of the camera and to the wall behind it (1..60).
    height : float, metres
        Ceiling height (1.5..4).
    floor, ceiling, left_wall, right_wall, back_wall, front_wall : Texture
    props : tuple of Prop
    """

    left: float = 2.0
    right: float = 2.0
    ahead: float = 12.0
    behind: float = 3.0
    height: float = 2.8
    floor: Texture = _default("tiles", (110, 115, 120), 0.4, 0.5)
    ceiling: Texture = _default("tiles", (205, 205, 200), 0.2, 0.6)
    left_wall: Texture = _default("flat", (170, 185, 195), 0.3, 1.0)
    right_wall: Texture = _default("flat", (170, 185, 195), 0.3, 1.0)
    back_wall: Texture = _default("posters", (160, 175, 190), 0.5, 0.5)
    front_wall: Texture = _default("flat", (170, 185, 195), 0.3, 1.0)
    props: tuple = ()

    def __post_init__(self) -> None:
        for name, lo, hi in (("left", 0.5, 30.0), ("right", 0.5, 30.0), ("ahead", 1.0, 60.0),
                             ("behind", 1.0, 60.0), ("height", 1.5, TILE_METRES)):
            object.__setattr__(self, name, check_number(f"room {name}", getattr(self, name), minimum=lo, maximum=hi))
        for name in ("floor", "ceiling", "left_wall", "right_wall", "back_wall", "front_wall"):
            if not isinstance(getattr(self, name), Texture):
                raise TypeError(f"room {name} must be a Texture, got {type(getattr(self, name)).__name__}")
        object.__setattr__(self, "props", check_tuple_of("room props", self.props, Prop))
        for i, prop in enumerate(self.props):
            lo, hi = prop.low, prop.high
            if lo[0] < -self.left or hi[0] > self.right or lo[2] < -self.behind or hi[2] > self.ahead:
                raise ValueError(f"room props[{i}] must stand inside the room (x in [{-self.left}, {self.right}], "
                                 f"z in [{-self.behind}, {self.ahead}]), got x {lo[0]:.2f}..{hi[0]:.2f}, "
                                 f"z {lo[2]:.2f}..{hi[2]:.2f}")
            if prop.height > self.height:
                raise ValueError(f"room props[{i}] height must be at most the ceiling's {self.height}, "
                                 f"got {prop.height}")

    @property
    def low(self) -> np.ndarray:
        return np.array([-self.left, 0.0, -self.behind])

    @property
    def high(self) -> np.ndarray:
        return np.array([self.right, self.height, self.ahead])

    def textures(self) -> tuple[Texture, ...]:
        """The six room textures in :data:`SURFACES` order."""
        return (self.left_wall, self.right_wall, self.floor, self.ceiling, self.front_wall, self.back_wall)

    def contains(self, x, z, *, margin: float) -> np.ndarray:
        """Whether floor points are inside the room, ``margin`` metres from every wall."""
        x, z = np.asarray(x), np.asarray(z)
        return ((x > -self.left + margin) & (x < self.right - margin)
                & (z > -self.behind + margin) & (z < self.ahead - margin))


@dataclass(frozen=True)
class Surface:
    """One textured plane: ``axis`` of its normal (0 x, 1 y, 2 z), the way it faces, its coordinates.

    ``along`` is the world axis of the first natural coordinate; the second is
    height (``y``) for walls and ``z`` for horizontal surfaces.
    """

    name: str
    axis: int
    facing: float
    along: int
    texture: Texture
    prop: int = -1

    @property
    def second(self) -> int:
        return 2 if self.axis == 1 else 1

    @property
    def vertical(self) -> bool:
        return self.axis != 1

    def natural(self, points: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Natural coordinates (metres) of hit points given as (x, y, z) arrays."""
        return points[self.along], points[self.second]

    def texture_coordinates(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Texture (u, v) in metres: walls put the floor at the bottom of the tile."""
        if self.vertical:
            return a, np.float32(TILE_METRES) - b
        return a, b


def room_surfaces(room: Room) -> list[Surface]:
    """The room's six surfaces (indices as :data:`SURFACES`), then five per prop (four sides and the top)."""
    textures = room.textures()
    surfaces = [
        Surface("left", 0, +1.0, 2, textures[0]), Surface("right", 0, -1.0, 2, textures[1]),
        Surface("floor", 1, +1.0, 0, textures[2]), Surface("ceiling", 1, -1.0, 0, textures[3]),
        Surface("front", 2, +1.0, 0, textures[4]), Surface("back", 2, -1.0, 0, textures[5]),
    ]
    for i, prop in enumerate(room.props):
        surfaces += [
            Surface(f"prop{i}-left", 0, -1.0, 2, prop.texture, i),
            Surface(f"prop{i}-right", 0, +1.0, 2, prop.texture, i),
            Surface(f"prop{i}-top", 1, +1.0, 0, prop.texture, i),
            Surface(f"prop{i}-front", 2, -1.0, 0, prop.texture, i),
            Surface(f"prop{i}-back", 2, +1.0, 0, prop.texture, i),
        ]
    return surfaces


# Surface index offset of a prop face entered along axis a from its low (0) or high (1) side, at 2 * a + side;
# the bottom (never seen from above the floor) counts as the top.
_PROP_FACE = np.array([0, 1, 2, 2, 3, 4], np.int16)


def trace(room: Room, origin: np.ndarray, rays: tuple[np.ndarray, np.ndarray, np.ndarray],
          prop_masks: list[np.ndarray | None]) -> tuple[np.ndarray, np.ndarray]:
    """The nearest surface along each ray.

    Parameters
    ----------
    room : Room
    origin : (3,) float
        Camera centre, inside the room.
    rays : three (N,) float32
        Ray directions (x, y, z); a hit is at ``origin + t * ray``.
    prop_masks : list of (N,) bool or None, one per prop
        Rays that may hit the prop (from its projected outline; ``None`` for all).

    Returns
    -------
    t : (N,) float32
        Ray parameter of the hit.
    surface : (N,) int16
        Index into :func:`room_surfaces`.
    """
    low, high = room.low.astype(np.float32), room.high.astype(np.float32)
    o = origin.astype(np.float32)
    n = rays[0].shape[0]
    t = np.full(n, np.inf, np.float32)
    surface = np.zeros(n, np.int16)
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in range(3):
            d = rays[axis]
            positive = d > 0
            wall = np.where(positive, high[axis], low[axis])
            ta = (wall - o[axis]) / d
            ta[d == 0] = np.inf
            closer = ta < t
            t[closer] = ta[closer]
            surface[closer] = 2 * axis + positive[closer]
        for i, prop in enumerate(room.props):
            mask = prop_masks[i]
            idx = np.arange(n) if mask is None else np.nonzero(mask)[0]
            if idx.size == 0:
                continue
            lo, hi = prop.low.astype(np.float32), prop.high.astype(np.float32)
            enter = np.full(idx.size, -np.inf, np.float32)
            leave = np.full(idx.size, np.inf, np.float32)
            entry_axis = np.zeros(idx.size, np.int16)
            entry_high = np.zeros(idx.size, bool)
            for axis in range(3):
                d = rays[axis][idx]
                t_lo = (lo[axis] - o[axis]) / d
                t_hi = (hi[axis] - o[axis]) / d
                near = np.minimum(t_lo, t_hi)
                far = np.maximum(t_lo, t_hi)
                flat = d == 0
                inside = (o[axis] > lo[axis]) & (o[axis] < hi[axis])
                near[flat] = -np.inf if inside else np.inf
                far[flat] = np.inf if inside else -np.inf
                later = near > enter
                enter[later] = near[later]
                entry_axis[later] = axis
                entry_high[later] = (d < 0)[later]
                np.minimum(leave, far, out=leave)
            hit = (enter < leave) & (enter > 0) & (enter < t[idx])
            if not hit.any():
                continue
            rows = idx[hit]
            t[rows] = enter[hit]
            surface[rows] = 6 + 5 * i + _PROP_FACE[2 * entry_axis[hit] + entry_high[hit]]
    return t, surface
