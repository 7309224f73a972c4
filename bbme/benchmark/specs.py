"""Benchmark configurations, targets and the bound model: data under ``bench/specs/``, read here.

The files ship in the wheel as :mod:`bbme.benchspecs`; ``bbme bench`` reads
them once per process. Nothing here measures.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources

from ..params import Params

__all__ = ["BenchConfig", "DetectorSetting", "load_spec", "configs", "default_configs", "quick_configs",
           "paper_config", "default_batch", "targets_spec", "bound_model"]


@dataclass(frozen=True)
class DetectorSetting:
    """One whole-detector measurement: ``Detector(preset=preset, maps=maps)``, frame by frame with
    ``process``, or with ``pipelined`` through ``submit``/``collect`` (one frame in flight)."""

    preset: str
    maps: bool
    pipelined: bool = False


@dataclass(frozen=True)
class BenchConfig:
    """One benchmark setting: input size, the detector's parameters, and where its frames come from.

    ``frames`` is the size of the rotating set of frames; ``clip`` a printf
    pattern of a real clip's frames relative to the data folder (``None``:
    generated frames); ``detector`` the whole-detector measurements;
    ``busy_cores`` the loads (other processes each keeping a core busy) the
    maps=True detector measurements are repeated under.
    """

    name: str
    width: int
    height: int
    scale: int
    block_size: int
    search_range: int
    frames: int = 16
    clip: str | None = None
    detector: tuple[DetectorSetting, ...] = ()
    busy_cores: tuple[int, ...] = ()
    about: str = field(default="", compare=False)

    @property
    def params(self) -> Params:
        return Params(block_size=self.block_size, search_range=self.search_range, scale=self.scale)

    @property
    def geometry(self):
        return self.params.geometry((self.height, self.width, 3))

    @property
    def label(self) -> str:
        where = f", frames of {self.clip.split('/')[-2]}" if self.clip else ""
        return (f"{self.width}x{self.height} scale {self.scale} "
                f"S={self.block_size} R={self.search_range}{where}")


@lru_cache(maxsize=None)
def load_spec(name: str) -> dict:
    """The parsed ``bench/specs/<name>.json``."""
    text = resources.files("bbme.benchspecs").joinpath(f"{name}.json").read_text(encoding="utf-8")
    return json.loads(text)


def _config(name: str, entry: dict) -> BenchConfig:
    settings = tuple(DetectorSetting(preset=d["preset"], maps=bool(d["maps"]),
                                     pipelined=bool(d.get("pipelined", False))) for d in entry.get("detector", ()))
    return BenchConfig(name=name, width=entry["width"], height=entry["height"], scale=entry["scale"],
                       block_size=entry["block_size"], search_range=entry["search_range"],
                       frames=entry.get("frames", 16), clip=entry.get("clip"), detector=settings,
                       busy_cores=tuple(entry.get("busy_cores", ())), about=entry.get("about", ""))


@lru_cache(maxsize=None)
def _configs() -> dict:
    return {name: _config(name, entry) for name, entry in load_spec("configs")["configs"].items()}


def configs() -> dict[str, BenchConfig]:
    """Every named configuration, in the file's order."""
    return dict(_configs())


def default_configs() -> list[str]:
    """What ``bbme bench`` measures without ``--configs``."""
    return list(load_spec("configs")["default"])


def quick_configs() -> list[str]:
    """What ``bbme bench --quick`` measures."""
    return list(load_spec("configs")["quick"])


def paper_config() -> str:
    """The name of the paper's setting (batched rows, ``--fail-below`` and the CPU targets are there)."""
    return load_spec("configs")["paper"]


def default_batch() -> int:
    return int(load_spec("configs")["batch"])


def targets_spec() -> dict:
    return load_spec("targets")


def bound_model() -> dict:
    """The GPU bound model's constants (``bench/specs/bounds.json``)."""
    return dict(load_spec("bounds")["gpu"])
