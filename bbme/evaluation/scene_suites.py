"""Suites of scene specs: the matrix of camera motions, walker paths, rooms and distractors.

``standard`` crosses every camera motion with walker-free sequences (one with
rich and one with poor textures) and with walkers that approach (near and
far), cross both ways (near and far), recede, come in pairs or threes, or
hardly stand out (low contrast); the ``follow`` camera gets its own followed
walkers. Each
sequence draws its room style (corridor, office, warehouse, hall, bare room,
patterned room), texture richness, camera build, walker size, speed and
clothes, lighting and sensor from a generator seeded by the suite seed and
the sequence's place, so a suite is the same every time and every seed gives
another one. ``small`` is six short 320x240 sequences for tests.
"""

from __future__ import annotations

import math

import numpy as np

from .camera import Camera, CameraPath, camera_positions, focal_length, project, rotation
from .lighting import Lighting, LightSpot
from .room import Prop, Room
from .scene_checks import check_choice
from .scene_spec import SceneSpec, walker_path
from .textures import Texture
from .walkers import CLOTHING, Walker

__all__ = ["SUITES", "suite_specs", "STYLES", "WALKER_CONFIGS", "FOLLOW_CONFIGS"]

SUITES = {
    "standard": ("every camera motion, walker-free and with every walker path, across room styles "
                 "(56 sequences of 90 frames)"),
    "small": "six short 320x240 sequences covering the camera motions and walker paths, for tests (24 frames)",
}

STYLES = ("corridor", "office", "warehouse", "hall", "bare", "patterned")

#: Walker configurations used with every camera motion except ``follow``.
WALKER_CONFIGS = ("approaching-near", "approaching-far", "crossing-lr-near", "crossing-rl-far", "receding",
                  "pair", "crowd", "low-contrast")

#: Walker configurations of the ``follow`` camera.
FOLLOW_CONFIGS = ("followed-lr", "followed-rl", "followed-and-approaching", "followed-low-contrast")

_MOTIONS = ("static", "pan", "forward", "forward_yaw", "shake", "follow")

_ATTEMPTS = 60

#: No walker starts farther than this, metres.
_FARTHEST_START = 12.0


def suite_specs(name: str, *, seed: int, width: int | None, height: int | None, frames: int | None
                ) -> list[tuple[str, SceneSpec]]:
    """(name, spec) for every sequence of suite ``name``; see :data:`SUITES`.

    ``width``, ``height`` and ``frames`` left ``None`` take the suite's own
    (640x480 and 90 frames for ``standard``, 320x240 and 24 for ``small``).
    """
    check_choice("suite name", name, SUITES)
    small = name == "small"
    width = (320 if small else 640) if width is None else width
    height = (240 if small else 480) if height is None else height
    if name == "standard":
        frames = 90 if frames is None else frames
        plan = []
        for motion in _MOTIONS:
            plan += [(motion, "empty-rich"), (motion, "empty-poor")]
            plan += [(motion, c) for c in (FOLLOW_CONFIGS if motion == "follow" else WALKER_CONFIGS)]
    else:
        frames = 24 if frames is None else frames
        plan = [("static", "approaching-near"), ("pan", "crossing-rl-far"), ("forward", "empty-rich"),
                ("forward_yaw", "receding"), ("shake", "empty-poor"), ("follow", "followed-lr")]
    out = []
    for place, (motion, config) in enumerate(plan):
        rng = np.random.default_rng([seed, place, _MOTIONS.index(motion)])
        spec = _draw(rng, motion, config, place, width=width, height=height, frames=frames, small=small)
        out.append((f"{name}-s{seed}-{place:02d}-{motion}-{config}", spec))
    return out


def _draw(rng, motion, config, place, *, width, height, frames, small) -> SceneSpec:
    """A valid spec for (motion, config): parameters drawn until nobody runs into anything."""
    last = None
    for _ in range(_ATTEMPTS):
        try:
            return _attempt(rng, motion, config, place, width=width, height=height, frames=frames, small=small)
        except ValueError as exc:
            last = exc
    raise RuntimeError(f"no valid scene for {motion}/{config} in {_ATTEMPTS} draws; last problem: {last}")


def _attempt(rng, motion, config, place, *, width, height, frames, small) -> SceneSpec:
    # Most robot cameras run at 30 fps; some at 25 or 15.
    fps = 30.0 if small else float(rng.choice([30.0, 30.0, 30.0, 25.0, 15.0]))
    duration = frames / fps
    camera = _camera(rng, motion, duration)
    style = STYLES[(place + (place // len(STYLES))) % len(STYLES)]
    if config.startswith("empty"):
        richness = "rich" if config == "empty-rich" else "poor"
    else:
        richness = ("rich", "medium", "poor")[int(rng.integers(3))]
    walkers = _walkers(rng, config, camera, duration)
    room = _room(rng, style, richness, camera, walkers, duration)
    _check_clear_ahead(camera, room, np.arange(frames + 1) / fps)
    lighting = _lighting(rng, style, room)
    noise = float(rng.uniform(1.0, 5.0))
    jpeg = int(rng.integers(55, 92)) if rng.random() < 0.25 else None
    blur = float(rng.uniform(0.3, 0.7)) if (rng.random() < 0.2 and not small) else 0.0
    spec = SceneSpec(camera=camera, room=room, walkers=walkers, lighting=lighting, noise=round(noise, 2),
                     jpeg_quality=jpeg, motion_blur=round(blur, 2), lens_blur=_r(rng, 0.3, 1.0),
                     width=width, height=height, fps=fps,
                     frames=frames, seed=int(rng.integers(2**31)))
    _check_in_view(spec)
    return spec


#: Every visible walker of a suite's sequence is in view for at least this share of its frames,
#: or this many seconds when that is less (people cross the view quickly).
_IN_VIEW = 0.5
_IN_VIEW_SECONDS = 1.5


def _check_in_view(spec: SceneSpec) -> None:
    """Raise ValueError when a walker would spend most of the sequence out of the picture or beyond a wall."""
    if not any(w.visible for w in spec.walkers):
        return
    focal = focal_length(spec.width, spec.camera.hfov)
    paths = [walker_path(spec, k) for k in range(len(spec.walkers))]
    followed = [p for p, w in zip(paths, spec.walkers) if w.path == "followed"]
    camera = CameraPath(spec.camera, frames=spec.frames, fps=spec.fps, focal=focal, width=spec.width,
                        seed=[0], target=followed[0].positions if followed else None)
    times = np.arange(spec.frames) / spec.fps
    origins, angles = camera.positions(times), camera.angles(times)
    for k, (path, walker) in enumerate(zip(paths, spec.walkers)):
        if not walker.visible:
            continue
        feet = path.positions(times)
        seen = 0
        for origin, (yaw, pitch, roll), foot in zip(origins, angles, feet):
            chest = np.array([[foot[0], 0.6 * walker.height, foot[1]]])
            x, y, depth = project(chest, origin, rotation(yaw, pitch, roll), focal, spec.width, spec.height)
            inside = bool(spec.room.contains(foot[0], foot[1], margin=0.0))  # not hidden beyond a wall
            seen += bool(inside and depth[0] > 0 and 0 <= x[0] < spec.width and 0 <= y[0] < spec.height)
        if seen < min(_IN_VIEW * spec.frames, _IN_VIEW_SECONDS * spec.fps):
            raise ValueError(f"walkers[{k}] is in view in only {seen} of {spec.frames} frames")


#: A driving robot keeps at least this much free floor ahead of it, metres.
_CLEAR_AHEAD = 2.0


def _check_clear_ahead(camera: Camera, room: Room, times: np.ndarray) -> None:
    """A robot that drives does not drive up to a wall or a prop: raise ValueError when it would."""
    if camera.speed == 0:
        return
    position = camera_positions(camera, times)[:, [0, 2]]
    heading = np.radians(camera.yaw) + np.radians(camera.yaw_rate) * times
    direction = np.stack([np.sin(heading), np.cos(heading)], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo, hi = np.array([-room.left, -room.behind]), np.array([room.right, room.ahead])
        exit_t = np.where(direction > 0, (hi - position) / direction, (lo - position) / direction)
        free = np.nanmin(np.where(direction != 0, exit_t, np.inf), axis=1)
        for prop in room.props:
            plo, phi = prop.low[[0, 2]], prop.high[[0, 2]]
            t1, t2 = (plo - position) / direction, (phi - position) / direction
            enter = np.nanmax(np.minimum(t1, t2), axis=1)
            leave = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (enter < leave) & (enter > 0)
            free = np.where(hit, np.minimum(free, enter), free)
    if (free < _CLEAR_AHEAD).any():
        raise ValueError(f"the camera drives within {free.min():.2f} m of what is ahead of it")


def _r(rng, lo, hi, digits=2) -> float:
    return round(float(rng.uniform(lo, hi)), digits)


def _sign(rng) -> int:
    return 1 if rng.random() < 0.5 else -1


def _camera(rng, motion, duration: float) -> Camera:
    common = dict(hfov=_r(rng, 50, 80, 1), height=_r(rng, 0.6, 1.2), pitch=_r(rng, -6, 2, 1),
                  vignetting=_r(rng, 0.05, 0.35))
    if motion == "static":
        return Camera("static", **common)
    if motion == "pan":
        return Camera("pan", yaw_rate=_sign(rng) * _r(rng, 5, 25, 1), **common)
    if motion == "forward":
        return Camera("forward", speed=_r(rng, 0.3, 1.0), shake=_r(rng, 0, 0.4), **common)
    if motion == "forward_yaw":
        # At most a 75 degree turn over the sequence: a robot rounding a corner, not circling.
        rate = min(_r(rng, 5, 15, 1), round(75.0 / duration, 1))
        return Camera("forward_yaw", speed=_r(rng, 0.3, 0.8), yaw_rate=_sign(rng) * rate, **common)
    if motion == "shake":
        speed = 0.0 if rng.random() < 0.5 else _r(rng, 0.3, 0.7)
        return Camera("shake", speed=speed, shake=_r(rng, 0.6, 2.0), **common)
    return Camera("follow", speed=0.0 if rng.random() < 0.7 else _r(rng, 0.2, 0.4),
                  follow_lag=_r(rng, 0.08, 0.3), shake=_r(rng, 0, 0.5), **common)


def _person(rng, *, low_contrast=False) -> dict:
    height = _r(rng, 1.1, 1.35) if rng.random() < 0.15 else _r(rng, 1.5, 1.9)
    contrast = _r(rng, 0.05, 0.15) if low_contrast else _r(rng, 0.25, 0.85)
    clothing = "plain" if low_contrast else CLOTHING[int(rng.integers(len(CLOTHING)))]
    return dict(height=height, contrast=contrast, clothing=clothing)


def _walkers(rng, config, camera: Camera, duration: float) -> tuple:
    half_view = math.tan(math.radians(camera.hfov) / 2)
    closing = camera.speed  # the camera drives toward what is ahead

    def approaching(end_lo, end_hi, speed_lo, speed_hi, **looks):
        speed = _r(rng, speed_lo, speed_hi)
        end = _r(rng, end_lo, end_hi)
        # Starting where it will end up near the camera, but no farther than 12 m (long sequences end nearer).
        start = min(end + (speed + closing) * duration, _FARTHEST_START)
        return Walker("approaching", distance=round(start, 2),
                      lateral=_r(rng, -0.7, 0.7), angle=_r(rng, -12, 12, 1), speed=speed, **looks)

    def crossing(direction, near):
        distance = _r(rng, 2.0, 3.8) if near else _r(rng, 6.0, 11.0)
        speed = _r(rng, 1.1, 2.0) if near else _r(rng, 0.5, 1.3)
        lateral = None if near else round(-direction * distance * half_view * _r(rng, 0.1, 0.7), 2)
        return Walker("crossing", distance=distance, lateral=lateral, direction=direction, speed=speed,
                      angle=_r(rng, -20, 20, 1), **_person(rng))

    def receding():
        return Walker("receding", distance=_r(rng, 1.5, 3.0), lateral=_r(rng, -0.6, 0.6), angle=_r(rng, -12, 12, 1),
                      speed=round(max(_r(rng, 0.6, 1.6), closing + 0.4), 2), **_person(rng))

    def followed(direction, **looks):
        return Walker("followed", distance=_r(rng, 2.5, 5.0), lateral=round(-direction * _r(rng, 0.0, 1.0), 2),
                      direction=direction, speed=min(_r(rng, 0.7, 1.6), round(max(0.3, 8.0 / duration), 2)),
                      angle=_r(rng, -15, 15, 1), **looks)

    if config.startswith("empty"):
        # A follow camera without anyone to see still follows someone: a path nobody walks visibly.
        return (followed(_sign(rng), visible=False),) if camera.motion == "follow" else ()
    table = {
        "approaching-near": lambda: (approaching(1.8, 2.8, 0.8, 1.7, **_person(rng)),),
        "approaching-far": lambda: (approaching(5.0, 8.0, 0.5, 1.0, **_person(rng)),),
        "crossing-lr-near": lambda: (crossing(+1, True),),
        "crossing-rl-far": lambda: (crossing(-1, False),),
        "receding": lambda: (receding(),),
        "pair": lambda: (approaching(2.0, 4.0, 0.8, 1.5, **_person(rng)), crossing(_sign(rng), False)),
        "crowd": lambda: (crossing(+1, True), crossing(-1, False), approaching(4.0, 7.0, 0.6, 1.2, **_person(rng))),
        "low-contrast": lambda: (approaching(2.5, 4.0, 0.7, 1.4, **_person(rng, low_contrast=True)),),
        "followed-lr": lambda: (followed(+1, **_person(rng)),),
        "followed-rl": lambda: (followed(-1, **_person(rng)),),
        "followed-and-approaching": lambda: (followed(_sign(rng), **_person(rng)),
                                             approaching(2.0, 4.0, 0.8, 1.5, **_person(rng))),
        "followed-low-contrast": lambda: (followed(_sign(rng), **_person(rng, low_contrast=True)),),
    }
    return table[config]()


# Wall colours: paint, concrete, wood, brick; floors darker.
def _wall_colour(rng) -> tuple:
    base = rng.uniform(120, 215)
    tint = rng.normal(0, 12, 3)
    return tuple(int(np.clip(base + t, 0, 255)) for t in tint)


def _floor_colour(rng) -> tuple:
    base = rng.uniform(60, 150)
    tint = rng.normal(0, 15, 3)
    return tuple(int(np.clip(base + t, 0, 255)) for t in tint)


def _wall_texture(rng, style, richness) -> Texture:
    colour = _wall_colour(rng)
    if richness == "poor" or style == "bare":
        return Texture("flat", colour, _r(rng, 0.0, 0.3), 1.0)
    contrast = _r(rng, 0.55, 0.9) if richness == "rich" else _r(rng, 0.25, 0.55)
    if style == "patterned":
        return Texture("stripes", colour, contrast, _r(rng, 0.04, 0.15, 3))
    choices = {"corridor": ("posters", "flat", "bricks", "stripes"), "office": ("posters", "natural", "bricks"),
               "warehouse": ("shelving", "bricks", "natural"), "hall": ("posters", "bricks", "stripes", "natural")}
    kind = choices[style][int(rng.integers(len(choices[style])))]
    scale = {"posters": _r(rng, 0.4, 0.8), "flat": 1.0, "bricks": _r(rng, 0.2, 0.3), "stripes": _r(rng, 0.05, 0.3, 3),
             "natural": _r(rng, 0.3, 1.5), "shelving": _r(rng, 0.8, 1.3)}[kind]
    return Texture(kind, colour, contrast if kind != "flat" else _r(rng, 0.0, 0.4), scale)


def _floor_texture(rng, style, richness) -> Texture:
    colour = _floor_colour(rng)
    if richness == "poor" or style == "bare":
        return Texture("natural", colour, _r(rng, 0.03, 0.12), _r(rng, 0.5, 2.0))
    contrast = _r(rng, 0.35, 0.65) if richness == "rich" else _r(rng, 0.15, 0.35)
    if style == "patterned":
        return Texture("tiles", colour, contrast, _r(rng, 0.15, 0.35))
    kinds = {"corridor": ("tiles", "natural"), "office": ("natural", "wood"), "warehouse": ("natural",),
             "hall": ("tiles", "wood", "natural")}[style]
    kind = kinds[int(rng.integers(len(kinds)))]
    scale = {"tiles": _r(rng, 0.3, 0.6), "natural": _r(rng, 0.3, 1.5), "wood": _r(rng, 0.12, 0.25)}[kind]
    return Texture(kind, colour, contrast, scale)


def _room(rng, style, richness, camera: Camera, walkers, duration) -> Room:
    width = {"corridor": (0.9, 1.6), "office": (2.0, 4.0), "warehouse": (1.5, 3.5), "hall": (4.0, 8.0),
             "bare": (1.5, 4.0), "patterned": (1.5, 3.0)}[style]
    left, right = _r(rng, *width), _r(rng, *width)
    if camera.motion == "follow" or any(w.path == "followed" for w in walkers):
        # The followed walker stays in the room: widen it to hold the whole walk.
        reach = max((w.distance * abs(math.tan(math.radians(w.angle))) + abs(w.lateral or 0) + w.speed * duration
                     for w in walkers if w.path == "followed"), default=2.0)
        left, right = max(left, reach + 0.8), max(right, reach + 0.8)
    if camera.motion == "forward_yaw":
        left, right = _room_for_arc(camera, duration, left, right)
    travel = camera.speed * duration
    farthest = max([w.distance + (w.speed * duration if w.path == "receding" else 0.0) for w in walkers] + [0.0])
    ahead = max(_r(rng, 8.0, 25.0), travel + 3.0, farthest + 1.5)
    height = {"hall": (3.2, 4.0), "warehouse": (3.0, 4.0)}.get(style, (2.4, 3.0))
    ceiling_colour = tuple(int(c) for c in np.clip(rng.normal(205, 15, 3), 0, 255))
    room = dict(left=left, right=right, ahead=round(ahead, 2), behind=_r(rng, 2.0, 5.0), height=_r(rng, *height),
                floor=_floor_texture(rng, style, richness),
                ceiling=Texture("tiles" if richness != "poor" else "flat", ceiling_colour, _r(rng, 0.1, 0.3),
                                _r(rng, 0.5, 1.2)),
                left_wall=_wall_texture(rng, style, richness), right_wall=_wall_texture(rng, style, richness),
                back_wall=_wall_texture(rng, style, richness), front_wall=_wall_texture(rng, style, richness))
    room["props"] = _props(rng, style, richness, room)
    return Room(**room)


def _room_for_arc(camera: Camera, duration: float, left: float, right: float) -> tuple[float, float]:
    """Side walls far enough for a robot driving an arc to keep free floor ahead of it to the end."""
    times = np.linspace(0.0, duration, 50)
    position = camera_positions(camera, times)
    heading = np.radians(camera.yaw) + np.radians(camera.yaw_rate) * times
    reach = position[:, 0] + (_CLEAR_AHEAD + 0.5) * np.sin(heading)
    return (round(max(left, -reach.min() + 0.5), 2), round(max(right, reach.max() + 0.5), 2))


def _props(rng, style, richness, room) -> tuple:
    """Furniture along the walls: cabinets in offices, shelf units in warehouses, pillars in halls."""
    count = {"office": 3, "warehouse": 3, "hall": 2}.get(style, 0)
    props = []
    for _ in range(int(rng.integers(0, count + 1))):
        side = _sign(rng)
        wall = room["right"] if side > 0 else room["left"]
        if style == "hall":
            w = d = _r(rng, 0.3, 0.6)
            h = room["height"]
            kind = Texture("natural", _wall_colour(rng), _r(rng, 0.2, 0.6), _r(rng, 0.3, 1.0))
        elif style == "warehouse":
            w, d, h = _r(rng, 0.4, 0.8), _r(rng, 1.0, 3.0), _r(rng, 1.8, min(3.0, room["height"]))
            kind = Texture("shelving", _floor_colour(rng), _r(rng, 0.4, 0.9), _r(rng, 0.8, 1.2))
        else:
            w, d, h = _r(rng, 0.4, 0.7), _r(rng, 0.6, 1.6), _r(rng, 0.7, 2.0)
            kind = Texture("natural" if richness == "poor" else "wood", _wall_colour(rng), _r(rng, 0.1, 0.5),
                           _r(rng, 0.15, 0.5))
        if wall < w + 0.9:
            continue
        x = side * (wall - w / 2 - _r(rng, 0.0, 0.2))
        z = _r(rng, 1.5, max(1.6, room["ahead"] - d))
        props.append(Prop(x=round(x, 2), z=z, width=w, depth=d, height=h, texture=kind))
    return tuple(props)


def _lighting(rng, style, room: Room) -> Lighting:
    glossy = style in ("corridor", "hall") and rng.random() < 0.6
    spots = ()
    if rng.random() < 0.3:
        surface = ("left", "right", "back", "floor")[int(rng.integers(4))]
        start = (_r(rng, 1.0, 6.0), _r(rng, 0.5, 1.8)) if surface != "floor" else (_r(rng, -1, 1), _r(rng, 2, 6))
        velocity = (_sign(rng) * _r(rng, 0.2, 1.2), _r(rng, -0.2, 0.2))
        spots = (LightSpot(surface, start, velocity, radius=_r(rng, 0.2, 0.6), strength=_r(rng, 30, 90, 1)),)
    return Lighting(ambient=_r(rng, 0.35, 0.8), lamp_spacing=_r(rng, 2.0, 4.0), exposure=_r(rng, 0.55, 1.2),
                    shadows=_r(rng, 0.15, 0.5),
                    flicker=_r(rng, 0.01, 0.05, 3) if rng.random() < 0.35 else 0.0,
                    flicker_hz=100.0 if rng.random() < 0.5 else 120.0,
                    gloss=_r(rng, 20, 70, 1) if glossy else 0.0, gloss_width=_r(rng, 0.03, 0.1, 3), spots=spots)
