"""The robot's camera: a pinhole on a moving base, and how it moves through a sequence.

World axes: ``x`` to the right of the robot's starting heading, ``y`` up from
the floor, ``z`` along the starting heading. The camera starts at
``(0, height, 0)``. Yaw turns it to the right, pitch tilts it up, roll turns
the image clockwise. Pixel ``(col, row)`` looks along
``(col + 0.5 - W/2, -(row + 0.5 - H/2), f)`` in the camera's frame, with
``f = (W/2) / tan(hfov/2)``; no lens distortion, a global shutter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene_checks import check_choice, check_number

__all__ = ["CAMERA_MOTIONS", "Camera", "CameraPath", "camera_positions", "focal_length", "pixel_rays", "rotation",
           "project"]

#: Camera motion -> what it is; the name groups results.
CAMERA_MOTIONS = {
    "static": "the robot stands still",
    "pan": "turning on the spot at a constant yaw rate",
    "forward": "driving straight ahead: the flow expands from the focus of expansion",
    "forward_yaw": "driving along an arc: forward flow plus a turn",
    "shake": "small random pitch, yaw and roll jitter, standing or driving straight",
    "follow": "yawing to keep one walker in the centre of the image",
}


@dataclass(frozen=True)
class Camera:
    """How the camera is built and how it moves.

    Parameters
    ----------
    motion : str
        One of :data:`CAMERA_MOTIONS`.
    hfov : float, degrees
        Horizontal field of view (20..120; default 60).
    height : float, metres
        Height of the lens above the floor (0.2..2.0; a robot's 0.6..1.2).
    pitch : float, degrees
        Constant tilt, positive up (-30..30).
    yaw : float, degrees
        Heading at the first frame, relative to the room's long axis (-180..180).
    yaw_rate : float, degrees per second
        Turn rate, positive to the right: non-zero for ``pan`` and
        ``forward_yaw``, zero otherwise.
    speed : float, metres per second
        Forward speed (0..3): positive for ``forward`` and ``forward_yaw``,
        zero for ``static`` and ``pan``; ``shake`` and ``follow`` may drive.
    shake : float, pixels
        Jitter of the image (standard deviation, 0..10): positive for
        ``shake``, allowed on top of any other motion.
    follow_lag : float, seconds
        Time constant with which ``follow`` catches up with its walker (0..2).
    vignetting : float
        Darkening of the image corners relative to the centre (0..0.8).
    """

    motion: str = "static"
    hfov: float = 60.0
    height: float = 0.9
    pitch: float = 0.0
    yaw: float = 0.0
    yaw_rate: float = 0.0
    speed: float = 0.0
    shake: float = 0.0
    follow_lag: float = 0.15
    vignetting: float = 0.2

    def __post_init__(self) -> None:
        check_choice("camera motion", self.motion, CAMERA_MOTIONS)
        for name, lo, hi in (("hfov", 20.0, 120.0), ("height", 0.2, 2.0), ("pitch", -30.0, 30.0),
                             ("yaw", -180.0, 180.0), ("yaw_rate", -180.0, 180.0), ("speed", 0.0, 3.0),
                             ("shake", 0.0, 10.0), ("follow_lag", 0.0, 2.0), ("vignetting", 0.0, 0.8)):
            object.__setattr__(self, name, check_number(f"camera {name}", getattr(self, name), minimum=lo, maximum=hi))
        turning = self.motion in ("pan", "forward_yaw")
        if turning != (self.yaw_rate != 0.0):
            need = "a non-zero" if turning else "a zero"
            raise ValueError(f"camera motion {self.motion!r} needs {need} yaw_rate, got {self.yaw_rate}")
        if self.motion in ("forward", "forward_yaw") and self.speed <= 0.0:
            raise ValueError(f"camera motion {self.motion!r} needs speed > 0, got {self.speed}")
        if self.motion in ("static", "pan") and self.speed != 0.0:
            raise ValueError(f"camera motion {self.motion!r} needs speed 0, got {self.speed}")
        if self.motion == "shake" and self.shake <= 0.0:
            raise ValueError(f"camera motion 'shake' needs shake > 0 pixels, got {self.shake}")


def focal_length(width: int, hfov_degrees: float) -> float:
    """Focal length in pixels of a ``width``-pixel image with a ``hfov_degrees`` field of view."""
    return (width / 2.0) / math.tan(math.radians(hfov_degrees) / 2.0)


def pixel_rays(width: int, height: int, focal: float) -> np.ndarray:
    """(3, H*W) float32: every pixel's ray in the camera frame, row by row, z = ``focal``."""
    cols = np.arange(width, dtype=np.float32) + np.float32(0.5 - width / 2.0)
    rows = -(np.arange(height, dtype=np.float32) + np.float32(0.5 - height / 2.0))
    rays = np.empty((3, height, width), np.float32)
    rays[0] = cols[None, :]
    rays[1] = rows[:, None]
    rays[2] = np.float32(focal)
    return rays.reshape(3, -1)


def rotation(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """(3, 3) float64 camera-to-world rotation for angles in radians (yaw right, pitch up, roll clockwise)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    r_yaw = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    r_pitch = np.array([[1, 0, 0], [0, cp, sp], [0, -sp, cp]])
    r_roll = np.array([[cr, sr, 0], [-sr, cr, 0], [0, 0, 1]])
    return r_yaw @ r_pitch @ r_roll


def project(points: np.ndarray, position: np.ndarray, rot: np.ndarray, focal: float, width: int,
            height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Image coordinates of world points.

    Parameters
    ----------
    points : (N, 3) float
    position : (3,) camera centre; rot : (3, 3) camera-to-world rotation

    Returns
    -------
    x, y : (N,) float64
        Continuous image coordinates (pixel ``col`` spans ``col .. col + 1``).
    depth : (N,) float64
        Distance along the optical axis; points with depth <= 0 are behind the camera.
    """
    local = (np.asarray(points, np.float64) - position) @ rot
    depth = local[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = width / 2.0 + focal * local[:, 0] / depth
        y = height / 2.0 - focal * local[:, 1] / depth
    return x, y, depth


def camera_positions(camera: Camera, times) -> np.ndarray:
    """(N, 3) camera centres at ``times`` seconds: a straight line, or an arc when turning while driving."""
    times = np.atleast_1d(np.asarray(times, np.float64))
    yaw0 = math.radians(camera.yaw)
    rate = math.radians(camera.yaw_rate)
    out = np.empty((len(times), 3))
    out[:, 1] = camera.height
    if rate == 0.0:
        out[:, 0] = camera.speed * math.sin(yaw0) * times
        out[:, 2] = camera.speed * math.cos(yaw0) * times
    else:
        radius = camera.speed / rate
        out[:, 0] = radius * (math.cos(yaw0) - np.cos(yaw0 + rate * times))
        out[:, 2] = radius * (np.sin(yaw0 + rate * times) - math.sin(yaw0))
    return out


class CameraPath:
    """Where the camera is and how it is turned at any time of a sequence.

    Parameters
    ----------
    camera : Camera
    frames : int
    fps : float
    focal : float
        Focal length in pixels (shake is stated in pixels).
    width : int
        Image width (roll shake is stated at the image's edge).
    seed : sequence of int
        Seed of the shake.
    target : callable or None
        For ``follow``: ``target(times) -> (N, 2)`` floor positions ``(x, z)``
        of the walker to keep centred.
    """

    def __init__(self, camera: Camera, *, frames: int, fps: float, focal: float, width: int, seed,
                 target=None):
        self.camera = camera
        self.fps = float(fps)
        frame_times = np.arange(frames + 2, dtype=np.float64) / fps - 1.0 / fps  # one frame of margin
        self._frame_times = frame_times
        self._base_yaw = self._yaw_of(frame_times, target)
        rng = np.random.default_rng(seed)
        jitter = rng.standard_normal((3, frames + 2))
        if frames + 2 >= 3:
            # Vibration is not white: neighbouring frames are correlated a little.
            jitter = (jitter + 0.6 * np.roll(jitter, 1, axis=1) + 0.6 * np.roll(jitter, -1, axis=1)) / math.sqrt(1.72)
        # Rows: pitch (a robot rolling over the floor nods most), yaw, roll (stated at the image's edge).
        amplitude = camera.shake / focal
        self._shake = jitter * np.array([[amplitude], [0.5 * amplitude], [0.5 * camera.shake / (width / 2.0)]])

    def _yaw_of(self, times: np.ndarray, target) -> np.ndarray:
        cam = self.camera
        yaw0 = math.radians(cam.yaw)
        if cam.motion != "follow":
            return yaw0 + math.radians(cam.yaw_rate) * times
        if target is None:
            raise ValueError("camera motion 'follow' needs a walker to follow")
        position = camera_positions(cam, times)
        walker = np.asarray(target(times), np.float64)
        wanted = np.unwrap(np.arctan2(walker[:, 0] - position[:, 0], walker[:, 1] - position[:, 2]))
        if cam.follow_lag <= 0:
            return wanted
        alpha = 1.0 - math.exp(-(1.0 / self.fps) / cam.follow_lag)
        yaw = np.empty_like(wanted)
        yaw[0] = wanted[0]
        for k in range(1, len(wanted)):
            yaw[k] = yaw[k - 1] + alpha * (wanted[k] - yaw[k - 1])
        return yaw

    def positions(self, times) -> np.ndarray:
        """(N, 3) camera centres at ``times`` (seconds)."""
        return camera_positions(self.camera, times)

    def angles(self, times) -> np.ndarray:
        """(N, 3) yaw, pitch, roll in radians at ``times`` (seconds), shake included."""
        times = np.atleast_1d(np.asarray(times, np.float64))
        ft = self._frame_times
        yaw = np.interp(times, ft, self._base_yaw)
        shake = np.stack([np.interp(times, ft, row) for row in self._shake])
        pitch = math.radians(self.camera.pitch) + shake[0]
        return np.stack([yaw + shake[1], pitch, shake[2]], axis=1)

    def pose(self, time: float) -> tuple[np.ndarray, np.ndarray]:
        """Camera centre (3,) and camera-to-world rotation (3, 3) at ``time`` seconds."""
        yaw, pitch, roll = self.angles(time)[0]
        return self.positions(time)[0], rotation(yaw, pitch, roll)
