"""The scene generator: seeded sequences of a robot's camera moving through a room, with exact ground truth.

A :class:`SceneSpec` describes a sequence: the camera (``static``, ``pan``,
``forward``, ``forward_yaw``, ``shake``, ``follow``), the room (textured
floor, walls, ceiling, furniture), the walkers (approaching, crossing,
receding, followed), the light (lamps, flicker, reflections, light spots) and
the sensor (noise, JPEG, motion blur). :func:`make_sequence` turns it into an
:class:`~bbme.evaluation.sequence.Sequence` whose frames are rendered on
demand, the same every time, and whose truth boxes are read from the
renderer's own per-pixel object ids. :func:`suite` builds the standard matrix
of sequences; :func:`write_sequence` writes one in the MOTChallenge layout.
``docs/SCENES.md`` describes the model, the parameters and the file format.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Mapping
from typing import Iterator

import numpy as np

from ..params import check_int
from .camera import CAMERA_MOTIONS, Camera, camera_positions
from .lighting import Lighting, LightSpot
from .renderer import RenderedFrame, World
from .room import SURFACES, Prop, Room
from .scene_checks import check_choice
from .scene_files import contact_sheet, write_sequence
from .scene_spec import SceneSpec, spec_from_dict, spec_to_dict, walker_path
from .scene_suites import SUITES, suite_specs
from .sequence import Sequence, TruthBox
from .textures import TEXTURE_KINDS, Texture
from .walkers import CLOTHING, WALKER_PATHS, Walker

__all__ = [
    "SceneSpec", "Camera", "Room", "Prop", "Texture", "Walker", "Lighting", "LightSpot",
    "CAMERA_MOTIONS", "WALKER_PATHS", "TEXTURE_KINDS", "CLOTHING", "SURFACES",
    "MIN_BOX_SIZE", "LABEL_RATE", "RenderedFrame",
    "render", "iter_frames", "relative_motion", "motion_labels", "boxes_from_ids", "truth", "make_sequence", "default_name",
    "spec_to_dict", "spec_from_dict", "suite", "SUITES", "write_sequence", "contact_sheet",
]

#: Boxes narrower or shorter than this many pixels are left out of the truth.
MIN_BOX_SIZE = 4

#: Metres per second: a walker approaches (recedes) when its distance to the camera
#: shrinks (grows) faster than this and faster than it moves sideways.
LABEL_RATE = 0.2


@functools.lru_cache(maxsize=8)
def _world(spec: SceneSpec) -> World:
    return World(spec)


def render(spec: SceneSpec, index: int) -> RenderedFrame:
    """Frame ``index`` of the sequence ``spec`` describes, with its object ids and depth.

    Parameters
    ----------
    spec : SceneSpec
    index : int
        0 .. ``spec.frames - 1``.

    Returns
    -------
    RenderedFrame
        ``image`` (H, W, 3) uint8 BGR, ``object_ids`` (H, W) int16 (walker
        ``k`` is ``k + 1``), ``depth`` (H, W) float32 metres.
    """
    _check_spec(spec)
    _check_index(spec, index)
    return _world(spec).render(int(index))


def iter_frames(spec: SceneSpec) -> Iterator[np.ndarray]:
    """Every frame of ``spec``, in order, (H, W, 3) uint8 BGR."""
    _check_spec(spec)
    world = _world(spec)
    for index in range(spec.frames):
        yield world.render(index).image


def relative_motion(spec: SceneSpec) -> list[dict[int, tuple[float, float, float]]]:
    """Per frame, each visible walker's motion relative to the camera: track id -> (distance, radial, lateral).

    ``distance`` is the floor distance from the camera to the walker's feet
    (metres); ``radial`` the rate at which it grows and ``lateral`` the speed
    across the line of sight (metres per second), from the walker's velocity
    minus the camera's over one frame interval centred on the frame. A walker
    approaching at ``radial < 0`` reaches the camera in ``-distance / radial``
    seconds. Track ids are those of the truth boxes (walker ``k`` is ``k + 1``).
    """
    _check_spec(spec)
    cam = spec.camera
    dt = 1.0 / spec.fps
    times = np.arange(spec.frames) * dt
    camera_now = camera_positions(cam, times)[:, [0, 2]]
    camera_velocity = (camera_positions(cam, times + dt / 2) - camera_positions(cam, times - dt / 2))[:, [0, 2]] / dt
    out: list[dict[int, tuple[float, float, float]]] = [{} for _ in range(spec.frames)]
    for k, walker in enumerate(spec.walkers):
        if not walker.visible:
            continue
        path = walker_path(spec, k)
        offset = path.positions(times) - camera_now
        distance = np.linalg.norm(offset, axis=1)
        sight = offset / np.maximum(distance, 1e-9)[:, None]
        relative = path.velocity[None, :] - camera_velocity
        radial = np.sum(relative * sight, axis=1)
        lateral = np.abs(relative[:, 0] * sight[:, 1] - relative[:, 1] * sight[:, 0])
        for i in range(spec.frames):
            out[i][k + 1] = (float(distance[i]), float(radial[i]), float(lateral[i]))
    return out


def motion_labels(spec: SceneSpec) -> list[dict[int, str]]:
    """Per frame, each visible walker's label (walker index -> one of ``LABELS``) from :func:`relative_motion`.

    ``followed`` for the walker a ``follow`` camera keeps centred;
    ``approaching`` when ``radial < -LABEL_RATE`` and ``|radial| >= lateral``;
    ``receding`` when ``radial > LABEL_RATE`` and ``radial >= lateral``;
    ``crossing`` when ``lateral >= LABEL_RATE`` and ``lateral > |radial|``;
    ``""`` when the walker is nearly still relative to the camera.
    """
    _check_spec(spec)
    followed = {k for k, w in enumerate(spec.walkers) if w.path == "followed"}
    return [{track - 1: _label(track - 1 in followed, radial, lateral)
             for track, (_, radial, lateral) in frame.items()} for frame in relative_motion(spec)]


def _label(followed: bool, radial: float, lateral: float) -> str:
    if followed:
        return "followed"
    if radial < -LABEL_RATE and -radial >= lateral:
        return "approaching"
    if radial > LABEL_RATE and radial >= lateral:
        return "receding"
    if lateral >= LABEL_RATE and lateral > abs(radial):
        return "crossing"
    return ""


def boxes_from_ids(object_ids: np.ndarray, labels: Mapping[int, str], *, min_size: int = MIN_BOX_SIZE
                   ) -> list[TruthBox]:
    """The bounding box of each object's pixels, ``x1``/``y1`` exclusive, in object-id order.

    Parameters
    ----------
    object_ids : (H, W) int
        0 for background, ``k + 1`` for walker ``k``.
    labels : mapping walker index -> label
    min_size : int
        Boxes narrower or shorter than this are dropped.
    """
    boxes = []
    for value in np.unique(object_ids):
        if value <= 0:
            continue
        mask = object_ids == value
        rows = np.nonzero(mask.any(axis=1))[0]
        cols = np.nonzero(mask.any(axis=0))[0]
        x0, x1, y0, y1 = int(cols[0]), int(cols[-1]) + 1, int(rows[0]), int(rows[-1]) + 1
        if x1 - x0 < min_size or y1 - y0 < min_size:
            continue
        boxes.append(TruthBox(int(value), x0, y0, x1, y1, labels.get(int(value) - 1, "")))
    return boxes


def truth(spec: SceneSpec) -> dict[int, list[TruthBox]]:
    """Frame index -> true boxes, for the frames where a walker is visible (others are absent)."""
    _check_spec(spec)
    world = _world(spec)
    labels = motion_labels(spec)
    out = {}
    for index in range(spec.frames):
        boxes = boxes_from_ids(world.object_ids(index), labels[index])
        if boxes:
            out[index] = boxes
    return out


class _LazyTruth(Mapping):
    """The truth of a spec, computed in full the first time anything asks for it."""

    def __init__(self, spec: SceneSpec):
        self._spec = spec
        self._boxes: dict[int, list[TruthBox]] | None = None

    def _all(self) -> dict[int, list[TruthBox]]:
        if self._boxes is None:
            self._boxes = truth(self._spec) if any(w.visible for w in self._spec.walkers) else {}
        return self._boxes

    def __getitem__(self, index):
        return self._all()[index]

    def __iter__(self):
        return iter(self._all())

    def __len__(self) -> int:
        return len(self._all())


def make_sequence(spec: SceneSpec, *, name: str | None = None) -> Sequence:
    """A :class:`~bbme.evaluation.sequence.Sequence` of ``spec``'s frames and truth.

    Frames are rendered lazily by ``sequence.frames()``, identically every
    time; the truth is computed on first access (walker-free specs have none).
    ``kind`` is ``"generated"``, ``camera`` the camera motion, ``info`` the
    spec as JSON-ready data (:func:`spec_from_dict` rebuilds it).
    """
    _check_spec(spec)
    if name is None:
        name = default_name(spec)
    elif not isinstance(name, str) or not name:
        raise TypeError(f"name must be a non-empty string or None, got {name!r}")
    return Sequence(name=name, frames=functools.partial(iter_frames, spec), frame_count=spec.frames,
                    fps=spec.fps, truth=_LazyTruth(spec), kind="generated", camera=spec.camera.motion,
                    info={"source": "generated by bbme.evaluation.scenes", "spec": spec_to_dict(spec)})


def default_name(spec: SceneSpec) -> str:
    """``<camera>-<walker paths or "empty">-<6 hex digits of the spec's digest>``."""
    digest = hashlib.sha1(json.dumps(spec_to_dict(spec), sort_keys=True).encode()).hexdigest()[:6]
    paths = "+".join(w.path for w in spec.walkers if w.visible) or "empty"
    return f"{spec.camera.motion}-{paths}-{digest}"


def suite(name: str = "standard", *, seed: int = 0, width: int | None = None, height: int | None = None,
          frames: int | None = None) -> list[Sequence]:
    """The sequences of a named suite (:data:`SUITES`), each made with :func:`make_sequence`.

    Parameters
    ----------
    name : str
        ``"standard"``: every camera motion without walkers (rich and poor
        textures) and with every walker configuration, across room styles,
        distractors and sensors (56 sequences, 640x480, 90 frames at 30, 25 or 15 fps).
        ``"small"``: six 320x240 sequences of 24 frames for tests.
    seed : int
        Another seed, another draw of every parameter.
    width, height, frames : int or None
        Override the suite's frame size and length.

    Returns
    -------
    list of Sequence
        Named ``<suite>-s<seed>-<place>-<camera>-<configuration>``.
    """
    check_choice("suite name", name, SUITES)
    seed = check_int("seed", seed, minimum=0)
    for label, value, lo, hi in (("width", width, 32, 4096), ("height", height, 32, 4096),
                                 ("frames", frames, 1, 100000)):
        if value is not None:
            check_int(label, value, minimum=lo, maximum=hi)
    return [make_sequence(spec, name=n) for n, spec in suite_specs(name, seed=seed, width=width, height=height,
                                                                     frames=frames)]


def _check_spec(spec) -> None:
    if not isinstance(spec, SceneSpec):
        raise TypeError(f"spec must be a SceneSpec, got {type(spec).__name__}")


def _check_index(spec: SceneSpec, index) -> None:
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)):
        raise TypeError(f"index must be an integer, got {type(index).__name__} {index!r}")
    if not 0 <= index < spec.frames:
        raise ValueError(f"index must be in 0..{spec.frames - 1}, got {index}")

