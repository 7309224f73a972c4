"""Named detector configurations: what the harness compares.

A configuration is keyword arguments of :class:`bbme.Detector` plus a
description. Users pass their own to :func:`bbme.evaluation.evaluate` as a
mapping ``name -> keyword arguments`` (or :class:`Configuration`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

from ..presets import PRESETS, Preset, resolve_preset, with_settings
from ..steering import steer

__all__ = ["Configuration", "CONFIGURATIONS", "DEFAULT_SELECTION", "parse_configuration", "resolve_configurations",
           "with_backend", "decide"]


@dataclass(frozen=True)
class Configuration:
    """A detector configuration: ``bbme.Detector(**detector)``."""

    name: str
    detector: Mapping = field(default_factory=dict)
    description: str = ""

    def as_dict(self) -> dict:
        detector = {k: (v.as_dict() if isinstance(v, Preset) else v) for k, v in self.detector.items()}
        return {"name": self.name, "detector": detector, "description": self.description}


def _named(name: str, detector: dict, description: str) -> tuple[str, Configuration]:
    return name, Configuration(name, MappingProxyType(detector), description)


_DEFAULT = PRESETS["default"]

#: The default preset's stages added one at a time, each a preset of its own (``docs/QUALITY.md``).
STAGES = {
    "+confidence": replace(PRESETS["paper"], name="+confidence", confidence=True,
                           vertical_distinctness=_DEFAULT.vertical_distinctness,
                           description="the paper's rule over the confident blocks only"),
    "+egomotion": replace(_DEFAULT, name="+egomotion", obstacles="columns", tracking=False, hold=1,
                          description="vertical registration, confidence, the ego-motion fit, moving blocks "
                                      "either way and changed ones; the paper's column projection"),
    "+regions": replace(_DEFAULT, name="+regions", tracking=False, hold=1,
                        description="as +egomotion, obstacles from regions of moving blocks"),
    "+tracking": replace(_DEFAULT, name="+tracking", hold=1,
                         description="as +regions, only confirmed tracks reported"),
}

#: The named configurations.
CONFIGURATIONS: Mapping[str, Configuration] = MappingProxyType(dict((
    _named("paper", {"preset": "paper"},
           "Kim & Do's rule on the bit-exact block search (the fastest kernel backend here)"),
    _named("default", {"preset": "default"},
           "the default preset: vertical registration, confidence, ego-motion, changed blocks, "
           "regions, tracking, steering with hysteresis"),
    _named("dis-paper", {"preset": "paper", "backend": "opencv-dis"},
           "OpenCV's DIS optical flow (ultrafast) feeding the paper's rule: the baseline to beat"),
    _named("dis-default", {"preset": "default", "backend": "opencv-dis"},
           "OpenCV's DIS optical flow (ultrafast) feeding the default preset's stages"),
    *(_named(name, {"preset": preset}, preset.description) for name, preset in STAGES.items()),
    _named("default-still-change", {"preset": replace(_DEFAULT, name="default-still-change",
                                                      moving_change_spreads=None)},
           "the default preset with changed blocks on a still camera only (no step 12c)"),
    _named("default-all-blocks", {"preset": replace(_DEFAULT, name="default-all-blocks", max_vertical=None)},
           "the default preset judging every block, also those the camera's motion slides vertically"),
)))

#: What ``bbme evaluate`` runs when no ``--config`` is given.
DEFAULT_SELECTION = ("paper", "default", "dis-paper", "dis-default")


def parse_configuration(text: str) -> Configuration:
    """A named configuration, or one with some of its preset's settings changed.

    ``"default"`` is :data:`CONFIGURATIONS` ``["default"]``;
    ``"default:spreads=2.5,min_region_blocks=4"`` is the same configuration
    with those :class:`~bbme.Preset` fields replaced
    (:func:`bbme.presets.with_settings`), named by the whole text, so that
    every variant a study measures can be run again from its name.

    Raises
    ------
    ValueError
        An unknown configuration or field, a malformed setting, a field set
        twice, or a value the preset refuses.
    TypeError
        A value of the wrong kind for its field (an int where a float is
        needed is accepted).
    """
    if not isinstance(text, str):
        raise TypeError(f"configuration must be a string, got {type(text).__name__} {text!r}")
    base_name, colon, settings = text.partition(":")
    if base_name not in CONFIGURATIONS:
        raise ValueError(f"configuration must be one of {sorted(CONFIGURATIONS)}, got {base_name!r}")
    base = CONFIGURATIONS[base_name]
    if not colon:
        return base
    preset = resolve_preset(base.detector.get("preset", "default"))
    try:
        tuned = with_settings(preset, settings, name=text)
    except (TypeError, ValueError) as exc:
        raise type(exc)(str(exc).replace(f"preset {text!r}", f"configuration {text!r}", 1)) from None
    return Configuration(text, MappingProxyType({**base.detector, "preset": tuned}),
                         f"{base.description}; with {settings}")


def resolve_configurations(configurations) -> dict[str, Configuration]:
    """Turn the ``configurations`` argument of :func:`~bbme.evaluation.evaluate` into ``name -> Configuration``.

    Accepted: one name, a sequence of names (of :data:`CONFIGURATIONS`, with
    settings changed as :func:`parse_configuration` reads them) or
    :class:`Configuration` objects, or a mapping ``name -> keyword arguments
    of bbme.Detector`` (or ``name -> Configuration``).
    """
    if isinstance(configurations, str):
        configurations = [configurations]
    if isinstance(configurations, Mapping):
        out = {}
        for name, value in configurations.items():
            if not isinstance(name, str) or not name:
                raise TypeError(f"configuration names must be non-empty strings, got {name!r}")
            if isinstance(value, Configuration):
                out[name] = Configuration(name, value.detector, value.description)
            elif isinstance(value, Mapping):
                out[name] = Configuration(name, dict(value), "")
            else:
                raise TypeError(f"configurations[{name!r}] must be a mapping of bbme.Detector keyword arguments "
                                f"or a Configuration, got {type(value).__name__} {value!r}")
    elif hasattr(configurations, "__iter__"):
        out = {}
        for item in configurations:
            if isinstance(item, Configuration):
                config = item
            elif isinstance(item, str):
                config = parse_configuration(item)
            else:
                raise TypeError(f"configurations must hold names or Configuration objects, "
                                f"got {type(item).__name__} {item!r}")
            if config.name in out:
                raise ValueError(f"configuration {config.name!r} is named twice")
            out[config.name] = config
    else:
        raise TypeError(f"configurations must be a name, a sequence of names or a mapping, "
                        f"got {type(configurations).__name__} {configurations!r}")
    if not out:
        raise ValueError("configurations must name at least one configuration, got none")
    return out


def with_backend(configurations: Mapping[str, Configuration], backend: str | None) -> dict[str, Configuration]:
    """Each configuration that names no backend, with ``backend`` (those that name one keep it)."""
    if backend is None:
        return dict(configurations)
    return {name: c if "backend" in c.detector else Configuration(name, {**c.detector, "backend": backend},
                                                                   c.description)
            for name, c in configurations.items()}


def decide(result, *, path_width: float, margin: float) -> str:
    """A configuration's steering decision for one frame's result, as a string.

    The detector's own (possibly smoothed) steering where its results carry
    one, else :func:`bbme.steer` of the result.
    """
    steering = getattr(result, "steering", None) or steer(result, path_width=path_width, margin=margin)
    return str(steering.decision)  # bbme.Decision is a str enum whose str() is its value
