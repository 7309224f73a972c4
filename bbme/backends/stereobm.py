"""The ``opencv-stereobm`` backend: the paper's own engine, as a comparison point.

Kim & Do search each block of the current frame in the previous frame with
OpenCV's block stereo matcher (``cvFindStereoCorrespondenceBM``). This backend
runs the same pipeline with :class:`cv2.StereoBM` doing the horizontal search,
so the benchmarks can set the kernels against it. It is **not** bit-exact with
the reference (``exact = False``) and is never chosen by ``backend="auto"``.

How StereoBM is set up
----------------------
* Preprocessing is OpenCV's: ``cv2.cvtColor(BGR2GRAY)`` and ``cv2.resize``
  with ``INTER_AREA`` at the integer scale. Both use fixed-point arithmetic
  that can round differently from :mod:`bbme.reference` by one grey level on a
  small fraction of pixels (about 0.3 % for the grey conversion; the 2x2 box
  average is identical).
* StereoBM matches pixel ``x`` of its *left* image to ``x - d`` in its
  *right* image. The reference's motion is ``m`` when ``cur[x] ~ prev[x - m]``
  (content moved right by ``m``), so the current frame is StereoBM's left
  image and the previous frame its right image, and StereoBM's disparity is
  the motion itself, with the reference's sign.
* ``minDisparity = -R`` and ``numDisparities`` is the smallest multiple of 16
  that is at least ``2R + 1``, so the searched disparities
  ``-R .. -R + numDisparities - 1`` cover ``[-R, R]``.
* ``blockSize`` is ``S`` when ``S`` is odd and ``S - 1`` when it is even
  (StereoBM needs an odd window), at least 5 and at most 255 and the
  processed frame's smaller side.
* The texture threshold, the uniqueness ratio and the speckle filter are off,
  so every pixel whose window and search range fit inside the frame gets a
  disparity. OpenCV's default x-Sobel prefilter (cap 31) is kept: it is part
  of how StereoBM matches. OpenCV's default thread count is left as it is
  (all cores).

How disparities map onto the block grid
---------------------------------------
Block ``(i, j)`` covers processed pixels ``[i*S, (i+1)*S) x [j*S, (j+1)*S)``.
Its motion is StereoBM's disparity at the block's centre pixel
``(i*S + S//2, j*S + S//2)``, whose ``blockSize`` window is the block itself
(less its first row and column when ``S`` is even, so the window never leaves
the block), rounded from StereoBM's 1/16 pixel fixed point to the nearest
integer. A disparity is *invalid*, and the
block's motion 0, when StereoBM marks it so (near the left and right edges,
where ``x - d`` leaves the frame for some searched ``d``), when it lies outside
``[-R, R]`` (the extra disparities the multiple of 16 adds), or when the
reference would not have considered it (its candidate block
``x0 - m .. x0 - m + S - 1`` not wholly inside the previous frame). The
block's cost is the SAD of its block against that candidate, as the
reference defines it; then the reference's reduction (steps 5 to 8) runs on
the motion field. A confidence stream's runner-up and textures (steps 4b and
4c) are the reference's functions of this stream's own processed frames and
motion field.
"""

from __future__ import annotations

import numpy as np

from .. import reference
from ..result import StepOutputs
from .base import Stream
from .host_opencv import HostOpenCVBackend

__all__ = ["StereoBMBackend", "StereoBMStream", "stereobm_settings", "disparity_to_motion"]

_MIN_WINDOW = 5
_MAX_WINDOW = 255
_FIXED_POINT_BITS = 4  # StereoBM's CV_16S disparities are in 1/16 pixel


def stereobm_settings(block_size: int, search_range: int, proc_height: int, proc_width: int) -> dict:
    """StereoBM's parameters for blocks of ``block_size`` and motions ``-search_range..search_range``.

    Returns
    -------
    dict
        ``min_disparity``, ``num_disparities`` and ``window`` (StereoBM's
        ``blockSize``).

    Raises
    ------
    ValueError
        When the processed frame is smaller than StereoBM's smallest window.
    """
    smallest_side = min(proc_height, proc_width)
    if smallest_side < _MIN_WINDOW:
        raise ValueError(
            f"opencv-stereobm needs processed frames of at least {_MIN_WINDOW}x{_MIN_WINDOW} pixels "
            f"(its smallest window), got {proc_height}x{proc_width}"
        )
    # An even S gets S - 1: centred on pixel S//2 of the block, the window then lies inside it.
    window = block_size if block_size % 2 else block_size - 1
    largest = min(_MAX_WINDOW, smallest_side if smallest_side % 2 else smallest_side - 1)
    window = max(_MIN_WINDOW, min(window, largest))
    num_disparities = max(16, -(-(2 * search_range + 1) // 16) * 16)
    return {"min_disparity": -search_range, "num_disparities": num_disparities, "window": window}


def disparity_to_motion(disparity: np.ndarray, block_size: int, search_range: int,
                        grid_height: int, grid_width: int, proc_width: int) -> np.ndarray:
    """Sample a StereoBM disparity map onto the block grid (see the module docstring).

    Parameters
    ----------
    disparity : (proc_height, proc_width) int16
        StereoBM's output, in 1/16 pixel; values below ``-16 R`` are invalid.
    block_size, search_range, grid_height, grid_width, proc_width : int

    Returns
    -------
    motion : (grid_height, grid_width) int32
        Rounded disparity at each block's centre; 0 where invalid.
    """
    s, r = block_size, search_range
    centre = s // 2
    sampled = disparity[centre: centre + grid_height * s: s, centre: centre + grid_width * s: s]
    sampled = sampled[:grid_height, :grid_width].astype(np.int32)
    valid = sampled >= (-r) * (1 << _FIXED_POINT_BITS)
    # Round half up from the 1/16 pixel fixed point; >> floors negatives too.
    motion = (sampled + (1 << (_FIXED_POINT_BITS - 1))) >> _FIXED_POINT_BITS
    candidate_x = (np.arange(grid_width, dtype=np.int32) * s)[None, :] - motion
    valid &= (np.abs(motion) <= r) & (candidate_x >= 0) & (candidate_x + s <= proc_width)
    return np.where(valid, motion, 0).astype(np.int32)


def _block_cost(prev: np.ndarray, cur: np.ndarray, motion: np.ndarray, block_size: int) -> np.ndarray:
    """SAD of each block of ``cur`` against its candidate ``motion`` in ``prev``, (gh, gw) int32."""
    s = block_size
    gh, gw = motion.shape
    rows = np.arange(gh * s)
    columns = (np.arange(gw)[:, None] * s - motion[:, :, None] + np.arange(s)[None, None, :])  # (gh, gw, s)
    block_rows = np.repeat(np.arange(gh), s)
    candidate = prev[rows[:, None, None], columns[block_rows]]  # (gh*s, gw, s)
    candidate = candidate.reshape(gh, s, gw, s).astype(np.int32)
    current = cur[: gh * s, : gw * s].astype(np.int32).reshape(gh, s, gw, s)
    return np.abs(current - candidate).sum(axis=(1, 3)).astype(np.int32)


class StereoBMStream(Stream):
    """The pipeline with ``cv2.StereoBM`` as the block search; the host is its device."""

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        super().__init__(backend, geometry, batch, confidence=confidence)
        import cv2

        self._cv2 = cv2
        g = geometry
        self.settings = stereobm_settings(g.block_size, g.search_range, g.proc_height, g.proc_width)
        matcher = cv2.StereoBM_create(numDisparities=self.settings["num_disparities"],
                                      blockSize=self.settings["window"])
        matcher.setMinDisparity(self.settings["min_disparity"])
        matcher.setTextureThreshold(0)
        matcher.setUniquenessRatio(0)
        matcher.setSpeckleWindowSize(0)
        matcher.setSpeckleRange(0)
        self._matcher = matcher
        self._frames = None
        # A full-size grey buffer is needed only between the colour conversion and the downscale.
        self._needs_grey = g.channels == 3 and g.scale > 1
        self._grey = [np.empty((g.height, g.width), np.uint8) if self._needs_grey else None
                      for _ in range(batch)]
        self._current = [np.empty((g.proc_height, g.proc_width), np.uint8) for _ in range(batch)]
        self._previous = [np.empty((g.proc_height, g.proc_width), np.uint8) for _ in range(batch)]
        self._disparity = [np.empty((g.proc_height, g.proc_width), np.int16) for _ in range(batch)]
        self._searched = [None] * batch  # the previous frames as searched: registered (step 3b) where asked
        self._motion = [None] * batch
        self._reduced = [None] * batch

    def search_work(self) -> str:
        st, g = self.settings, self.geometry
        low = st["min_disparity"]
        return (f"dense per-pixel disparity, numDisparities {st['num_disparities']} ({low}..{low + st['num_disparities'] - 1}, "
                f"a multiple of 16; bbme searches {2 * min(g.search_range, g.proc_width - g.block_size) + 1}), "
                f"window {st['window']}, sampled at block centres")

    def upload(self, frames):
        g = self.geometry
        expected = (self.batch,) + g.frame_shape
        if not isinstance(frames, np.ndarray) or frames.dtype != np.uint8 or frames.shape != expected:
            got = (f"{type(frames).__name__} {getattr(frames, 'dtype', '')} "
                   f"{getattr(frames, 'shape', '')}").strip()
            raise ValueError(f"frames must be a uint8 array of shape {expected}, got {got}")
        self._frames = frames

    def preprocess(self):
        cv2, g = self._cv2, self.geometry
        for k, frame in enumerate(self._frames):
            if g.scale == 1:
                if frame.ndim == 3:
                    cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY, dst=self._current[k])
                else:
                    np.copyto(self._current[k], frame)
                continue
            if frame.ndim == 3:
                cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY, dst=self._grey[k])
                grey = self._grey[k]
            else:
                grey = frame
            cropped = grey[: g.proc_height * g.scale, : g.proc_width * g.scale]
            cv2.resize(cropped, (g.proc_width, g.proc_height), dst=self._current[k],
                       interpolation=cv2.INTER_AREA)

    def match(self):
        g = self.geometry
        for k in range(self.batch):
            self._searched[k] = reference.registered_previous(self._previous[k], self._current[k], g.block_size,
                                                              g.vertical_range)
            # Left = current, right = previous: StereoBM's disparity is then the motion.
            self._matcher.compute(self._current[k], self._searched[k], self._disparity[k])
            self._motion[k] = disparity_to_motion(self._disparity[k], g.block_size, g.search_range,
                                                  g.grid_height, g.grid_width, g.proc_width)

    def reduce(self):
        self._reduced = [reference.reduce(m, self.geometry.search_range) for m in self._motion]

    def download(self, maps):
        g = self.geometry
        fields = maps or self.confidence
        out = []
        for k, (motion, r) in enumerate(zip(self._motion, self._reduced)):
            prev, cur = self._searched[k], self._current[k]
            out.append(StepOutputs(
                histogram=r["histogram"], threshold=r["threshold"], projection=r["projection"],
                column_top=r["column_top"], column_bottom=r["column_bottom"],
                motion=motion if fields else None,
                cost=_block_cost(prev, cur, motion, g.block_size) if fields else None,
                mask=r["mask"] if maps else None, motion_image=r["motion_image"] if maps else None,
                second=reference.runner_up(prev, cur, motion, g.block_size, g.search_range) if self.confidence else None,
                texture=reference.texture(cur, g.block_size) if self.confidence else None,
                vertical_texture=reference.vertical_texture(cur, g.block_size) if self.confidence else None,
            ))
        return out

    def advance(self):
        self._current, self._previous = self._previous, self._current

    def memory(self):
        """Bytes of the arrays this stream holds; OpenCV's internal work buffers are not counted."""
        g = self.geometry
        proc = g.proc_height * g.proc_width
        grid = g.grid_height * g.grid_width
        grey = g.height * g.width if self._needs_grey else 0
        # current + previous (uint8), disparity (int16), motion, cost, mask, motion image
        per_stream = grey + 2 * proc + 2 * proc + grid * (4 + 4 + 1 + 1)
        return {"device": 0, "host": self.batch * per_stream}


class StereoBMBackend(HostOpenCVBackend):
    """OpenCV's StereoBM doing the block search on the host CPU, for comparison."""

    family = "opencv-stereobm"
    exact = False
    VARIANTS = {"stereobm": "bbme.backends.stereobm:StereoBMStream"}
    engine = "StereoBM"
    needs = ("StereoBM_create", "StereoBM (calib3d)")
