"""The scene specification: one frozen, validated, JSON-ready description of a generated sequence."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from ..params import check_int
from .camera import Camera, camera_positions
from .lighting import Lighting, LightSpot
from .room import Prop, Room
from .scene_checks import check_number, check_tuple_of
from .textures import Texture
from .walkers import Walker, WalkerPath

__all__ = ["SceneSpec", "spec_to_dict", "spec_from_dict", "walker_path", "MAX_WALKERS"]

MAX_WALKERS = 16

# Clearances checked along every path, metres.
_WALKER_WALL_MARGIN = 0.15
_WALKER_CAMERA_GAP = 0.5
_CAMERA_WALL_MARGIN = 0.3
_PROP_MARGIN = 0.2


@dataclass(frozen=True)
class SceneSpec:
    """Everything that makes a generated sequence; the same spec renders the same frames.

    Parameters
    ----------
    camera : Camera
        Its build and motion; ``camera.motion`` names the sequence's camera.
    room : Room
        Walls, floor, ceiling, their textures, furniture.
    walkers : tuple of Walker
        People (0..16). A ``follow`` camera needs exactly one ``followed``
        walker, and only it may have one.
    lighting : Lighting
        Lamps, flicker, reflections, light spots.
    noise : float
        Standard deviation of the sensor noise in grey levels (0..50).
    jpeg_quality : int or None
        Compress every frame as JPEG at this quality (1..100); None leaves it.
    motion_blur : float
        Shutter open for this fraction of the frame interval (0..1), so
        whatever moves in the image smears; 0 is a sharp frame.
    lens_blur : float
        Standard deviation in pixels of the optics' blur (0..3; a webcam's
        lens is not pixel-sharp). Applied to the whole frame; truth boxes are
        the walkers' pixels before it.
    width, height : int
        Frame size in pixels (32..4096).
    fps : float
        Frame rate (1..240): speeds in m/s and deg/s become per-frame steps.
    frames : int
        Number of frames (1..100000).
    seed : int
        Seeds every random choice (textures, clothes, gait phases, shake,
        flicker, noise).
    """

    camera: Camera = field(default_factory=Camera)
    room: Room = field(default_factory=Room)
    walkers: tuple = ()
    lighting: Lighting = field(default_factory=Lighting)
    noise: float = 2.0
    jpeg_quality: int | None = None
    motion_blur: float = 0.0
    lens_blur: float = 0.5
    width: int = 640
    height: int = 480
    fps: float = 30.0
    frames: int = 60
    seed: int = 0

    def __post_init__(self) -> None:
        for name, kind in (("camera", Camera), ("room", Room), ("lighting", Lighting)):
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"{name} must be a {kind.__name__}, got {type(getattr(self, name)).__name__}")
        walkers = check_tuple_of("walkers", self.walkers, Walker)
        if len(walkers) > MAX_WALKERS:
            raise ValueError(f"walkers must hold at most {MAX_WALKERS} walkers, got {len(walkers)}")
        object.__setattr__(self, "walkers", walkers)
        object.__setattr__(self, "noise", check_number("noise", self.noise, minimum=0.0, maximum=50.0))
        if self.jpeg_quality is not None:
            object.__setattr__(self, "jpeg_quality", check_int("jpeg_quality", self.jpeg_quality, minimum=1,
                                                               maximum=100))
        object.__setattr__(self, "motion_blur", check_number("motion_blur", self.motion_blur, minimum=0.0,
                                                             maximum=1.0))
        object.__setattr__(self, "lens_blur", check_number("lens_blur", self.lens_blur, minimum=0.0, maximum=3.0))
        object.__setattr__(self, "width", check_int("width", self.width, minimum=32, maximum=4096))
        object.__setattr__(self, "height", check_int("height", self.height, minimum=32, maximum=4096))
        object.__setattr__(self, "fps", check_number("fps", self.fps, minimum=1.0, maximum=240.0))
        object.__setattr__(self, "frames", check_int("frames", self.frames, minimum=1, maximum=100000))
        object.__setattr__(self, "seed", check_int("seed", self.seed, minimum=0, maximum=2**63 - 1))
        self._check_follow()
        self._check_paths()

    def _check_follow(self) -> None:
        followed = [k for k, w in enumerate(self.walkers) if w.path == "followed"]
        if self.camera.motion == "follow" and len(followed) != 1:
            raise ValueError(f"camera motion 'follow' needs exactly one walker with path 'followed', "
                             f"got {len(followed)}")
        if self.camera.motion != "follow" and followed:
            raise ValueError(f"walkers[{followed[0]}] has path 'followed', which needs camera motion 'follow', "
                             f"got {self.camera.motion!r}")

    def _check_paths(self) -> None:
        """The camera stays in the room; nobody walks through a prop or into the camera.

        Walkers may pass through walls (as through a doorway): the wall hides
        them while they are beyond it.
        """
        room, cam = self.room, self.camera
        if cam.height >= room.height - 0.1:
            raise ValueError(f"camera height must be below the ceiling (room height {room.height} - 0.1), "
                             f"got {cam.height}")
        times = np.arange(self.frames + 1) / self.fps
        camera_xyz = camera_positions(cam, times)
        bad = ~room.contains(camera_xyz[:, 0], camera_xyz[:, 2], margin=_CAMERA_WALL_MARGIN)
        if bad.any():
            k = int(np.argmax(bad))
            raise ValueError(f"camera leaves the room at frame {k} "
                             f"(x {camera_xyz[k, 0]:.2f}, z {camera_xyz[k, 2]:.2f}); "
                             f"keep {_CAMERA_WALL_MARGIN} m from the walls (room left {room.left}, right {room.right}, "
                             f"ahead {room.ahead}, behind {room.behind})")
        self._check_props("camera", camera_xyz[:, [0, 2]], _CAMERA_WALL_MARGIN)
        for k, walker in enumerate(self.walkers):
            if walker.height >= room.height:
                raise ValueError(f"walkers[{k}] height must be below the ceiling ({room.height}), got {walker.height}")
            feet = walker_path(self, k).positions(times)
            gap = np.linalg.norm(feet - camera_xyz[:, [0, 2]], axis=1)
            if (gap < _WALKER_CAMERA_GAP).any():
                i = int(np.argmax(gap < _WALKER_CAMERA_GAP))
                raise ValueError(f"walkers[{k}] ({walker.path}) comes within {_WALKER_CAMERA_GAP} m of the camera "
                                 f"at frame {i} ({gap[i]:.2f} m): shorten the sequence, start it farther "
                                 f"or move it aside")
            self._check_props(f"walkers[{k}]", feet, _PROP_MARGIN)

    def _check_props(self, who: str, floor_xz: np.ndarray, margin: float) -> None:
        for j, prop in enumerate(self.room.props):
            lo, hi = prop.low, prop.high
            inside = ((floor_xz[:, 0] > lo[0] - margin) & (floor_xz[:, 0] < hi[0] + margin)
                      & (floor_xz[:, 1] > lo[2] - margin) & (floor_xz[:, 1] < hi[2] + margin))
            if inside.any():
                i = int(np.argmax(inside))
                raise ValueError(f"{who} runs into room props[{j}] at frame {i} "
                                 f"(x {floor_xz[i, 0]:.2f}, z {floor_xz[i, 1]:.2f})")


def walker_path(spec: SceneSpec, k: int, *, phase: float = 0.0) -> WalkerPath:
    """The path of ``spec.walkers[k]`` in world coordinates."""
    room = spec.room

    def inside(x, z) -> bool:
        return bool(room.contains(x, z, margin=_WALKER_WALL_MARGIN + 0.05))

    return WalkerPath(spec.walkers[k], camera_yaw=math.radians(spec.camera.yaw),
                      hfov=math.radians(spec.camera.hfov), phase=phase, inside=inside)


def spec_to_dict(spec: SceneSpec) -> dict:
    """The spec as plain JSON-ready data (tuples become lists)."""
    def plain(value):
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return value
    return plain(dataclasses.asdict(spec))


def spec_from_dict(data: dict) -> SceneSpec:
    """The inverse of :func:`spec_to_dict`: a spec from its plain data (as read from ``scene.json``)."""
    if not isinstance(data, dict):
        raise TypeError(f"data must be a dict, got {type(data).__name__}")

    def texture(d):
        return Texture(**{**d, "colour": tuple(d["colour"])})

    room = dict(data["room"])
    for name in ("floor", "ceiling", "left_wall", "right_wall", "back_wall", "front_wall"):
        room[name] = texture(room[name])
    room["props"] = tuple(Prop(**{**p, "texture": texture(p["texture"])}) for p in room.get("props", ()))
    lighting = dict(data["lighting"])
    lighting["spots"] = tuple(LightSpot(**{**s, "start": tuple(s["start"]), "velocity": tuple(s["velocity"])})
                              for s in lighting.get("spots", ()))
    rest = {k: v for k, v in data.items() if k not in ("camera", "room", "walkers", "lighting")}
    return SceneSpec(camera=Camera(**data["camera"]), room=Room(**room),
                     walkers=tuple(Walker(**w) for w in data.get("walkers", ())),
                     lighting=Lighting(**lighting), **rest)
