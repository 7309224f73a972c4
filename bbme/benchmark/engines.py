"""What the benchmark runs: the engines to measure, primed streams, and a stream driven step by step."""

from __future__ import annotations

from typing import Callable, Sequence

from .. import reference
from ..backends import backends as registry_backends
from ..backends import get_backend
from ..backends import variants as registry_variants
from .frames import FrameFeeder
from .report import REFERENCE_FAMILY
from .specs import BenchConfig

__all__ = ["STEPS", "DEVICE_STEPS", "split_names", "select_engines", "find_obstacles_for", "open_primed",
           "StepDriver"]

#: Steps of one frame, in pipeline order; ``obstacles`` is the host's step 9.
STEPS = ("upload", "preprocess", "match", "reduce", "download", "advance", "obstacles")
#: The steps that enqueue device work, timed on the device's clock where it has one.
DEVICE_STEPS = ("upload", "preprocess", "match", "reduce")


def split_names(values, what: str, allowed: Sequence[str] | None = None) -> list[str] | None:
    """Names from a list or a comma-separated string (None stays None), checked against ``allowed``."""
    if values is None:
        return None
    if isinstance(values, str):
        values = [values]
    out = [v.strip() for item in values for v in str(item).split(",") if v.strip()]
    if not out:
        raise ValueError(f"{what} must name at least one, got {values!r}")
    if allowed is not None:
        bad = [v for v in out if v not in allowed]
        if bad:
            raise ValueError(f"{what} must be among {list(allowed)}, got {bad}")
    return out


def _order(name: str) -> tuple:
    backend = get_backend(name)
    return (backend.family == REFERENCE_FAMILY, backend.comparison or not backend.exact)


def select_engines(backends=None, variants=None) -> tuple[list[str], list[tuple[str, str]]]:
    """The backends and (backend, variant) pairs to measure.

    Parameters
    ----------
    backends : str, list of str or None
        Backend names (comma-separated in a string); default every backend
        usable here. A name that is an alias of one already listed (the same
        backend object) is dropped: one row per device.
    variants : str, list of str or None
        Only these kernel variants; each must be a variant of some listed backend.

    Returns
    -------
    (names, engines)
        Kernel backends first, then comparison engines, then the reference.
    """
    names = split_names(backends, "backends") or registry_backends()
    seen, unique = [], []
    for name in names:
        backend = get_backend(name)  # an unknown or unusable name raises here, before any timing
        if not any(backend is other for other in seen):
            seen.append(backend)
            unique.append(name)
    names = sorted(unique, key=_order)
    chosen = split_names(variants, "variants")
    if chosen is not None:
        known = {v for name in names for v in registry_variants(name)}
        missing = [v for v in chosen if v not in known]
        if missing:
            raise ValueError(f"variants must be variants of {names} (any of {sorted(known)}), got {missing}")
    engines = [(name, v) for name in names for v in registry_variants(name) if chosen is None or v in chosen]
    return names, engines


def find_obstacles_for(config: BenchConfig) -> Callable:
    """The host's step 9 for one :class:`~bbme.result.StepOutputs` at ``config``."""
    params = config.params

    def find(out):
        return reference.find_obstacles(
            out.projection, out.column_top, out.column_bottom, block_size=params.block_size,
            scale=params.scale, min_column_blocks=params.min_column_blocks,
        )
    return find


def open_primed(backend_name: str, variant: str, config: BenchConfig, batch: int = 1, *, frames=None):
    """Open a stream at ``config`` and give it its first frame.

    ``frames`` is the rotating set to feed (default :func:`~bbme.benchmark.frames.bench_frames`).

    Returns
    -------
    (stream, feeder)
    """
    from .frames import bench_frames

    backend = get_backend(backend_name)
    stream = backend.open_stream(config.geometry, variant=variant, batch=batch)
    feeder = FrameFeeder(bench_frames(config) if frames is None else frames, batch)
    first = stream.run(feeder.next(), maps=False)
    if first is not None:
        raise RuntimeError(f"{backend_name}/{variant}: the first frame of a stream must give no result")
    return stream, feeder


class StepDriver:
    """Runs a primed stream one step at a time, the device synchronized after each.

    ``prepare`` takes the next frames (untimed); then :meth:`step` runs the
    steps of :data:`STEPS` in order. With ``preloaded`` frame sets (frames on
    the device) the upload step is :meth:`Stream.use_preloaded` of set ``k``
    per frame.
    """

    def __init__(self, stream, feeder: FrameFeeder, find: Callable, *, preloaded: int = 0):
        self.stream = stream
        self.feeder = feeder
        self.find = find
        self.preloaded = preloaded
        self._frames = None
        self._outputs = None
        self._count = 0

    def prepare(self) -> None:
        if not self.preloaded:
            self._frames = self.feeder.next()

    def enqueue(self, name: str) -> None:
        """Enqueue step ``name`` of :data:`DEVICE_STEPS` without waiting for it."""
        stream = self.stream
        if name == "upload":
            if self.preloaded:
                stream.use_preloaded(self._count % self.preloaded)
            else:
                stream.upload(self._frames)
            self._count += 1
        elif name in DEVICE_STEPS:
            getattr(stream, name)()
        else:
            raise ValueError(f"step must be one of {DEVICE_STEPS}, got {name!r}")

    def step(self, name: str) -> None:
        """Run step ``name`` and wait for the device."""
        if name in DEVICE_STEPS:
            self.enqueue(name)
            self.stream.synchronize()
        elif name == "download":
            self._outputs = self.stream.download(False)
        elif name == "advance":
            self.stream.advance()
        elif name == "obstacles":
            for out in self._outputs:
                self.find(out)
        else:
            raise ValueError(f"step must be one of {STEPS}, got {name!r}")

    def frame(self) -> None:
        """One whole frame, step by step."""
        self.prepare()
        for name in STEPS:
            self.step(name)
