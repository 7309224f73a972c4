"""The node's ROS parameters: every option of :class:`bbme.Detector`, the steering options, and the
node's own (transport, outputs, speeds). All are read once, at start.

The detector's options are taken from :class:`bbme.Detector`'s signature and
docstring, so each one is a parameter with its default and its description.
``variant`` (``None`` in Python) is the empty string here.
"""

from __future__ import annotations

import inspect
import re
from dataclasses import dataclass

from ..detector import Detector

__all__ = ["ParameterSpec", "detector_parameters", "NODE_PARAMETERS", "all_parameters", "TRANSPORTS"]

#: Image transports the node subscribes with: raw ``image`` or ``image/compressed``.
TRANSPORTS = ("raw", "compressed")
#: Detector options the node sets itself rather than taking as parameters (``fps`` is a node
#: parameter of its own, since no ROS parameter holds ``None``).
_NOT_PARAMETERS = {"maps", "fps"}


@dataclass(frozen=True)
class ParameterSpec:
    """One ROS parameter: its name, default (whose type is the parameter's) and description."""

    name: str
    default: object
    description: str
    #: The Python default is None, which the empty string stands for here.
    none_as_empty: bool = False


def _descriptions(doc: str) -> dict[str, str]:
    """``name -> description`` from a NumPy-style docstring's Parameters section."""
    section = re.search(r"Parameters\n\s*-+\n(.*?)(?:\n\s*\n\s*[A-Z]\w+\n\s*-+\n|\Z)", doc or "", re.S)
    out, names = {}, []
    for line in (section.group(1) if section else "").splitlines():
        entry = re.match(r"^\s{4}(\w+(?:, \w+)*) : ", line)
        if entry:
            names = entry.group(1).split(", ")
            out.update((name, "") for name in names)
        elif names and line.strip():
            for name in names:
                out[name] = (out[name] + " " + line.strip()).strip()
    return out


def detector_parameters() -> list[ParameterSpec]:
    """A :class:`ParameterSpec` for every keyword option of :class:`bbme.Detector`."""
    described = _descriptions(Detector.__doc__)
    specs = []
    for name, parameter in inspect.signature(Detector.__init__).parameters.items():
        if parameter.kind is not inspect.Parameter.KEYWORD_ONLY or name in _NOT_PARAMETERS:
            continue
        default = "" if parameter.default is None else parameter.default
        if not isinstance(default, (bool, int, float, str)):
            continue  # no ROS parameter type holds it
        description = described.get(name, f"bbme.Detector's {name}")
        if parameter.default is None:
            description += " The empty string stands for None."
        specs.append(ParameterSpec(name, default, description, none_as_empty=parameter.default is None))
    return specs


NODE_PARAMETERS = [
    ParameterSpec("transport", "raw", "'raw': subscribe to sensor_msgs/Image on 'image'; 'compressed': to "
                                      "sensor_msgs/CompressedImage on 'image/compressed'"),
    ParameterSpec("fps", 0.0, "the camera's frame rate, for times to contact in seconds; 0: unknown (frames only)"),
    ParameterSpec("publish_annotated", False, "publish the annotated frame (sensor_msgs/Image) on 'annotated'"),
    ParameterSpec("publish_cmd_vel", False, "publish a geometry_msgs/Twist for each decision on 'cmd_vel'"),
    ParameterSpec("forward_speed", 0.2, "cmd_vel linear.x for 'straight', m/s"),
    ParameterSpec("turn_forward_speed", 0.05, "cmd_vel linear.x while turning 'left' or 'right', m/s"),
    ParameterSpec("turn_speed", 0.5, "cmd_vel angular.z for 'left' (positive) and 'right' (negative), rad/s"),
]


def all_parameters() -> list[ParameterSpec]:
    """The detector's parameters, then the node's."""
    return detector_parameters() + NODE_PARAMETERS
