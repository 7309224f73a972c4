"""The ``numpy`` backend: the reference pipeline behind the stream interface."""

from __future__ import annotations

import numpy as np

from .. import reference
from ..result import StepOutputs
from .base import Backend, Stream


class ReferenceStream(Stream):
    """Runs :mod:`bbme.reference` step by step; the host is its device."""

    def __init__(self, backend, geometry, batch=1, *, confidence=False):
        super().__init__(backend, geometry, batch, confidence=confidence)
        self._frames = None
        self._current = None
        self._previous = None
        self._motion = self._cost = None
        self._reduced = None

    def upload(self, frames):
        self._frames = frames

    def preprocess(self):
        self._current = [reference.preprocess(f, self.geometry.scale) for f in self._frames]

    def match(self):
        g = self.geometry
        searched = [reference.registered_previous(p, c, g.block_size, g.vertical_range)
                    for p, c in zip(self._previous, self._current)]
        pairs = [reference.block_match(p, c, g.block_size, g.search_range) for p, c in zip(searched, self._current)]
        self._motion = [m for m, _ in pairs]
        self._cost = [c for _, c in pairs]
        if self.confidence:
            self._second = [reference.runner_up(p, c, m, g.block_size, g.search_range)
                            for p, c, m in zip(searched, self._current, self._motion)]
            self._texture = [reference.texture(c, g.block_size) for c in self._current]
            self._vertical_texture = [reference.vertical_texture(c, g.block_size) for c in self._current]

    def reduce(self):
        self._reduced = [reference.reduce(m, self.geometry.search_range) for m in self._motion]

    def download(self, maps):
        out = []
        for b, (motion, cost, r) in enumerate(zip(self._motion, self._cost, self._reduced)):
            field = maps or self.confidence
            out.append(StepOutputs(
                histogram=r["histogram"], threshold=r["threshold"], projection=r["projection"],
                column_top=r["column_top"], column_bottom=r["column_bottom"],
                motion=motion if field else None, cost=cost if field else None,
                mask=r["mask"] if maps else None, motion_image=r["motion_image"] if maps else None,
                second=self._second[b] if self.confidence else None,
                texture=self._texture[b] if self.confidence else None,
                vertical_texture=self._vertical_texture[b] if self.confidence else None,
            ))
        return out

    def advance(self):
        self._previous = self._current

    def memory(self):
        g = self.geometry
        frame = g.height * g.width * g.channels
        proc = g.proc_height * g.proc_width
        grid = g.grid_height * g.grid_width
        return {"device": 0, "host": self.batch * (frame + 2 * proc + grid * (4 + 4 + 1 + 1))}


class NumpyBackend(Backend):
    """The reference, on the host CPU: clear before clever, and the specification."""

    family = "numpy"
    VARIANTS = {"reference": "bbme.backends.numpy_backend:ReferenceStream"}

    @classmethod
    def probe(cls):
        return ["numpy"], {}

    @classmethod
    def open(cls, name):
        if name != "numpy":
            raise ValueError(f"backend 'numpy' takes no device, got {name!r}")
        return cls("numpy", kind="cpu", description=f"NumPy {np.__version__} reference on the host")
