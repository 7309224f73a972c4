"""The ``opencv-dis`` backend: OpenCV's DIS optical flow feeding the paper's rule, as a baseline.

Dense optical flow is the usual alternative to block matching for motion on
a moving camera. This backend replaces the block search (step 4) with
OpenCV's DIS flow (Kroeger et al., ECCV 2016) in its ``ULTRAFAST`` preset and
keeps everything else of the pipeline, so the evaluation harness can ask
whether a better motion field alone makes the paper's rule work. It is
**not** bit-exact with the reference (``exact = False``) and is never chosen
by ``backend="auto"``.

How a block's motion is made
----------------------------
* Preprocessing is the reference's, :func:`bbme.reference.preprocess`
  (grey, then the box downscale), so both engines see the same pixels.
* The flow is computed from the current processed frame to the previous one,
  ``flow = dis.calc(current, previous)``: it is then defined on the current
  frame's pixels, the frame whose blocks the reference searches for.
  ``current[y, x] ~ previous[y + v, x + u]``, while the reference's motion
  ``m`` means ``current[x] ~ previous[x - m]``; so a pixel's motion is
  ``-u``, positive when content moved to the right (checked on a known shift
  in ``tests/test_evaluation_dis.py``).
* Block ``(i, j)``'s motion is the **mean** of ``-u`` over its ``S x S``
  pixels, rounded to the nearest integer (halves away from zero) and clipped
  to ``[-R, R]`` and to the motions whose candidate block lies wholly inside
  the previous frame, as the reference requires (``0 <= j*S - m`` and
  ``j*S - m + S <= w``). The mean, not the median: DIS's flow is already
  smooth within a block, and on a block that straddles an object's edge the
  mean's in-between value still exceeds the background's motion.
* The block's cost is the reference's SAD of the block against the
  candidate at that motion; then the reference's reduction (steps 5 to 8)
  runs on the motion field.
* For presets with match confidence (steps 4b, 4c), the runner-up cost and
  the textures are the reference's, around the motion DIS gave: the same
  confidence test then judges DIS's field, and the same host stages follow.

DIS needs processed frames of at least 16 x 16 pixels (its patches are 8
pixels and it builds a pyramid); smaller ones are rejected when the stream
is opened. OpenCV's default thread count is left as it is.
"""

from __future__ import annotations

import numpy as np

from .. import reference
from ..result import StepOutputs
from .base import Stream
from .host_opencv import HostOpenCVBackend
from .stereobm import _block_cost

__all__ = ["DISBackend", "DISStream", "flow_to_motion", "MIN_SIDE"]

#: Smallest processed frame side DIS is given.
MIN_SIDE = 16


def flow_to_motion(flow_x: np.ndarray, block_size: int, search_range: int,
                   grid_height: int, grid_width: int, proc_width: int) -> np.ndarray:
    """Per block, the rounded mean motion ``-flow_x``, clipped as the module docstring says.

    Parameters
    ----------
    flow_x : (proc_height, proc_width) float32
        Horizontal flow from the current frame to the previous one, in pixels.
    block_size, search_range, grid_height, grid_width, proc_width : int

    Returns
    -------
    motion : (grid_height, grid_width) int32
    """
    s = block_size
    cells = flow_x[: grid_height * s, : grid_width * s].reshape(grid_height, s, grid_width, s)
    mean = -cells.mean(axis=(1, 3), dtype=np.float64)
    motion = np.trunc(mean + np.copysign(0.5, mean))  # round halves away from zero
    block_x = np.arange(grid_width, dtype=np.float64)[None, :] * s
    # The candidate block j*S - m .. j*S - m + S must lie inside the previous frame.
    lowest = np.maximum(-search_range, block_x + s - proc_width)
    highest = np.minimum(search_range, block_x)
    return np.clip(motion, lowest, highest).astype(np.int32)


class DISStream(Stream):
    """The pipeline with DIS optical flow as the block search; the host is its device."""

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        super().__init__(backend, geometry, batch, confidence=confidence)
        import cv2

        g = geometry
        if min(g.proc_height, g.proc_width) < MIN_SIDE:
            raise ValueError(f"opencv-dis needs processed frames of at least {MIN_SIDE}x{MIN_SIDE} pixels, "
                             f"got {g.proc_height}x{g.proc_width}")
        # One DIS object per stream: it keeps working buffers sized to the frame.
        self._dis = [cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST) for _ in range(batch)]
        self._frames = None
        self._current = [None] * batch
        self._previous = [None] * batch
        self._searched = [None] * batch  # the previous frames as matched: registered (step 3b) where asked
        self._motion = [None] * batch
        self._reduced = [None] * batch

    def search_work(self) -> str:
        return "dense optical flow (DIS ultrafast) per pixel, its mean per block"

    def upload(self, frames):
        g = self.geometry
        expected = (self.batch,) + g.frame_shape
        if not isinstance(frames, np.ndarray) or frames.dtype != np.uint8 or frames.shape != expected:
            got = (f"{type(frames).__name__} {getattr(frames, 'dtype', '')} "
                   f"{getattr(frames, 'shape', '')}").strip()
            raise ValueError(f"frames must be a uint8 array of shape {expected}, got {got}")
        self._frames = frames

    def preprocess(self):
        scale = self.geometry.scale
        self._current = [np.ascontiguousarray(reference.preprocess(f, scale)) for f in self._frames]

    def match(self):
        g = self.geometry
        for k in range(self.batch):
            self._searched[k] = reference.registered_previous(self._previous[k], self._current[k], g.block_size,
                                                              g.vertical_range)
            flow = self._dis[k].calc(self._current[k], self._searched[k], None)
            self._motion[k] = flow_to_motion(flow[..., 0], g.block_size, g.search_range,
                                             g.grid_height, g.grid_width, g.proc_width)

    def reduce(self):
        self._reduced = [reference.reduce(m, self.geometry.search_range) for m in self._motion]

    def download(self, maps):
        g = self.geometry
        out = []
        fields = maps or self.confidence
        for k, (motion, r) in enumerate(zip(self._motion, self._reduced)):
            previous, current = self._searched[k], self._current[k]
            cost = _block_cost(previous, current, motion, g.block_size) if fields else None
            confident = self.confidence
            out.append(StepOutputs(
                histogram=r["histogram"], threshold=r["threshold"], projection=r["projection"],
                column_top=r["column_top"], column_bottom=r["column_bottom"],
                motion=motion if fields else None, cost=cost,
                mask=r["mask"] if maps else None, motion_image=r["motion_image"] if maps else None,
                second=reference.runner_up(previous, current, motion, g.block_size, g.search_range)
                if confident else None,
                texture=reference.texture(current, g.block_size) if confident else None,
                vertical_texture=reference.vertical_texture(current, g.block_size) if confident else None,
            ))
        return out

    def advance(self):
        self._current, self._previous = self._previous, self._current

    def memory(self):
        """Bytes of the arrays this stream holds; DIS's internal pyramids are not counted."""
        g = self.geometry
        proc = g.proc_height * g.proc_width
        grid = g.grid_height * g.grid_width
        # current + previous (uint8), flow (2 x float32), motion, cost, mask, motion image
        per_stream = 2 * proc + 8 * proc + grid * (4 + 4 + 1 + 1)
        return {"device": 0, "host": self.batch * per_stream}


class DISBackend(HostOpenCVBackend):
    """OpenCV's DIS optical flow on the host CPU, feeding the paper's rule, for comparison."""

    family = "opencv-dis"
    exact = False
    VARIANTS = {"ultrafast": "bbme.backends.dis:DISStream"}
    engine = "DIS optical flow (ultrafast)"
    needs = ("DISOpticalFlow_create", "DISOpticalFlow (video)")
