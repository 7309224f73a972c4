"""The ``opencv-sad`` backend: the reference's block search built from OpenCV primitives, as a baseline.

The kernels' speed-up over StereoBM compares different work (StereoBM finds a
disparity for every pixel, over a multiple of 16 offsets). This backend does
the *same* work as the kernels, the usual way: per offset one
``cv2.absdiff`` of the current frame against the shifted previous frame and
the block sums of that difference from ``cv2.integral``; then, per block,
the least SAD with the reference's tie-break (the lowest rank of
:func:`bbme.reference.motion_rank`). It is bit-exact with the reference, so
the conformance suite runs it (``exact = True``); it is a comparison engine
(``comparison = True``), which ``backend="auto"`` and the CPU fallback never
choose.

How each step is done
---------------------
* Grey: ``cv2.transform`` with the reference's 14-bit weights as floats and an
  offset of 2**-15, which rounds exactly as ``(... + 2**13) >> 14`` does: every
  product and sum is exact in float32, so only the offset decides the rare
  halves, upwards (checked on all 2**24 colours when this was written; the
  conformance suite checks it wherever it runs). ``cv2.cvtColor`` rounds
  differently on about 0.3 % of pixels.
* Downscale: ``cv2.resize`` with ``INTER_AREA`` at scale 2 (its 2x2 path is
  ``(a + b + c + d + 2) >> 2``, the reference's rounding); other scales take
  the box sums from ``cv2.integral`` (``INTER_AREA`` rounds differently at
  scale 4).
* Search: for each motion ``m`` in tie-break order, ``D[y, x] = |cur[y, x] -
  prev[y, x - m]|`` over the columns where both exist, its integral image,
  and each block's sum from four corners, for the blocks whose candidate lies
  wholly inside the previous frame. The SADs of every offset are kept,
  (offsets, grid_h, grid_w), so the winner is the first least SAD in rank
  order, and a confidence stream's runner-up (step 4b) is the least SAD more
  than a pixel from the winner, from the same pass. The textures (step 4c) are
  the block sums of ``|cur[y, x + 1] - cur[y, x]|`` and of ``|cur[y + 1, x] - cur[y, x]|``,
  the same way.
* Steps 5-8: the reference's :func:`~bbme.reference.reduce`.
"""

from __future__ import annotations

import numpy as np

from .. import reference
from ..result import StepOutputs
from .base import Stream
from .host_opencv import HostOpenCVBackend

__all__ = ["OpenCVSADBackend", "OpenCVSADStream", "block_sums", "sad_search"]

#: The reference's grey weights as a 1x4 float matrix for ``cv2.transform``; the last column is added.
_GREY_MATRIX = np.array([[w / (1 << reference.GREY_SHIFT) for w in reference.GREY_WEIGHTS] + [2.0 ** -15]])
_NOT_INSIDE = np.iinfo(np.int32).max  # a candidate outside the previous frame; equal to reference.NO_RUNNER_UP


def block_sums(image: np.ndarray, block_size: int, first_column: int, columns: int, width: int | None = None):
    """Sums of ``block_size``-row bands of ``image`` over ``columns`` windows of ``width`` columns.

    Parameters
    ----------
    image : (rows, W) uint8
        ``rows`` a multiple of ``block_size``.
    block_size : int
        S: the band height and the stride between windows.
    first_column : int
        Left column of the first window; window ``t`` starts at ``first_column + S t``.
    columns : int
        Number of windows.
    width : int or None
        Columns per window (default S).

    Returns
    -------
    (rows // S, columns) int32
    """
    import cv2

    s = block_size
    width = s if width is None else width
    rows = image.shape[0]
    # int32 integral images hold the sums while the whole image sums below 2**31 (to 2160p); else float64.
    depth = cv2.CV_32S if 255 * image.size < 2**31 else cv2.CV_64F
    integral = cv2.integral(image, sdepth=depth)[0:rows + 1:s]
    left = integral[:, first_column:first_column + s * columns:s]
    right = integral[:, first_column + width:first_column + width + s * columns:s]
    bands = right - left
    return (bands[1:] - bands[:-1]).astype(np.int32)


def sad_search(prev: np.ndarray, cur: np.ndarray, block_size: int, search_range: int,
               out: np.ndarray | None = None):
    """Every block's SAD at every offset, the reference's candidates only.

    Parameters
    ----------
    prev, cur : (H, W) uint8
        The previous and current processed frames.
    block_size, search_range : int
        S and R.
    out : (K, H // S, W // S) int32 or None
        Where to write (allocated when None); K = 2 * min(R, W - S) + 1.

    Returns
    -------
    sads : (K, H // S, W // S) int32
        ``sads[k]`` holds the SADs of motion ``order[k]``; blocks whose
        candidate leaves the previous frame hold ``2**31 - 1``.
    order : (K,) int32
        The motions in increasing tie-break rank: 0, -1, 1, -2, 2, ...
    """
    import cv2

    s = block_size
    height, width = cur.shape
    gh, gw = height // s, width // s
    rows = gh * s
    extent = min(search_range, width - s)  # no candidate further than W - S fits in the frame
    order = np.array(reference.motion_order(extent), np.int32)
    if out is None:
        out = np.empty((len(order), gh, gw), np.int32)
    out.fill(_NOT_INSIDE)
    cur_rows, prev_rows = cur[:rows], prev[:rows]
    for k, m in enumerate(order.tolist()):
        lo, hi = max(0, m), min(width, width + m)  # columns x where cur[x] and prev[x - m] both exist
        j0 = -(-lo // s)
        j1 = min(gw, (hi - s) // s + 1) if hi >= s else 0  # blocks with x0 >= lo and x0 + S <= hi
        if j1 <= j0:
            continue
        diff = cv2.absdiff(cur_rows[:, lo:hi], prev_rows[:, lo - m:hi - m])
        out[k, :, j0:j1] = block_sums(diff, s, j0 * s - lo, j1 - j0)
    return out, order


class OpenCVSADStream(Stream):
    """The pipeline with the block search of :func:`sad_search`; the host is its device."""

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        super().__init__(backend, geometry, batch, confidence=confidence)
        import cv2

        self._cv2 = cv2
        g = geometry
        extent = min(g.search_range, g.proc_width - g.block_size)
        self._sads = np.empty((2 * extent + 1, g.grid_height, g.grid_width), np.int32)
        self._current = [np.empty((g.proc_height, g.proc_width), np.uint8) for _ in range(batch)]
        self._previous = [np.empty((g.proc_height, g.proc_width), np.uint8) for _ in range(batch)]
        self._frames = None
        # Per stream (motion, cost, second, texture, vertical texture); the last three None without confidence.
        self._fields = [None] * batch
        self._reduced = [None] * batch
        self._closed = False

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"this {self.backend.name} stream was closed")

    def search_work(self) -> str:
        g = self.geometry
        offsets = 2 * min(g.search_range, g.proc_width - g.block_size) + 1
        return f"block SAD, {offsets} offsets a block (cv2.absdiff + cv2.integral per offset)"

    def upload(self, frames):
        self._check_open()
        expected = (self.batch,) + self.geometry.frame_shape
        if not isinstance(frames, np.ndarray) or frames.dtype != np.uint8 or frames.shape != expected:
            got = (f"{type(frames).__name__} {getattr(frames, 'dtype', '')} "
                   f"{getattr(frames, 'shape', '')}").strip()
            raise ValueError(f"frames must be a uint8 array of shape {expected}, got {got}")
        self._frames = frames

    def _preprocess_one(self, frame: np.ndarray, out: np.ndarray) -> None:
        cv2, g = self._cv2, self.geometry
        grey = cv2.transform(frame, _GREY_MATRIX) if frame.ndim == 3 else frame
        s = g.scale
        if s == 1:
            np.copyto(out, grey)
        elif s == 2:
            cv2.resize(grey[: g.proc_height * 2, : g.proc_width * 2], (g.proc_width, g.proc_height), dst=out,
                       interpolation=cv2.INTER_AREA)
        else:
            cells = block_sums(np.ascontiguousarray(grey[: g.proc_height * s]), s, 0, g.proc_width)
            area = s * s
            np.copyto(out, (cells + area // 2) // area, casting="unsafe")

    def preprocess(self):
        self._check_open()
        for frame, out in zip(self._frames, self._current):
            self._preprocess_one(frame, out)

    def match(self):
        self._check_open()
        g = self.geometry
        for k in range(self.batch):
            cur = self._current[k]
            prev = reference.registered_previous(self._previous[k], cur, g.block_size, g.vertical_range)
            sads, order = sad_search(prev, cur, g.block_size, g.search_range, out=self._sads)
            best = sads.argmin(axis=0)  # the first least SAD in rank order: the reference's tie-break
            motion = order[best]
            cost = np.take_along_axis(sads, best[None], axis=0)[0]
            second = texture = vertical = None
            if self.confidence:
                near = np.abs(order[:, None, None] - motion[None]) <= 1
                second = np.where(near, _NOT_INSIDE, sads).min(axis=0).astype(np.int32)
                texture, vertical = self._texture(cur), self._vertical_texture(cur)
            self._fields[k] = (motion.astype(np.int32), cost.astype(np.int32), second, texture, vertical)

    def _texture(self, cur: np.ndarray) -> np.ndarray:
        g = self.geometry
        s = g.block_size
        if s == 1:
            return np.zeros(g.grid_shape, np.int32)
        rows = g.grid_height * s
        diff = self._cv2.absdiff(cur[:rows, 1:], cur[:rows, :-1])
        return block_sums(diff, s, 0, g.grid_width, width=s - 1)

    def _vertical_texture(self, cur: np.ndarray) -> np.ndarray:
        g = self.geometry
        s = g.block_size
        if s == 1:
            return np.zeros(g.grid_shape, np.int32)
        rows = g.grid_height * s
        diff = np.zeros((rows, cur.shape[1]), np.uint8)
        diff[:rows - 1] = self._cv2.absdiff(cur[1:rows], cur[:rows - 1])
        diff[s - 1::s] = 0  # the pairs that cross into the next block row
        return block_sums(diff, s, 0, g.grid_width)

    def reduce(self):
        self._check_open()
        self._reduced = [reference.reduce(fields[0], self.geometry.search_range) for fields in self._fields]

    def download(self, maps):
        self._check_open()
        fields = maps or self.confidence
        out = []
        for (motion, cost, second, texture, vertical), r in zip(self._fields, self._reduced):
            out.append(StepOutputs(
                histogram=r["histogram"], threshold=r["threshold"], projection=r["projection"],
                column_top=r["column_top"], column_bottom=r["column_bottom"],
                motion=motion if fields else None, cost=cost if fields else None,
                mask=r["mask"] if maps else None, motion_image=r["motion_image"] if maps else None,
                second=second, texture=texture, vertical_texture=vertical,
            ))
        return out

    def advance(self):
        self._check_open()
        self._current, self._previous = self._previous, self._current

    def close(self):
        self._closed = True
        self._frames = None
        self._fields = [None] * self.batch

    def memory(self):
        """Bytes of the arrays this stream holds; OpenCV's temporary images are not counted."""
        if self._closed:
            return {"device": 0, "host": 0}
        g = self.geometry
        proc = g.proc_height * g.proc_width
        grid = g.grid_height * g.grid_width
        return {"device": 0, "host": self._sads.nbytes + self.batch * (2 * proc + grid * (4 + 4 + 1 + 1))}


class OpenCVSADBackend(HostOpenCVBackend):
    """The reference's block search from OpenCV primitives on the host CPU, for comparison."""

    family = "opencv-sad"
    VARIANTS = {"sad": "bbme.backends.sad:OpenCVSADStream"}
    engine = "absdiff + integral block SAD search"
