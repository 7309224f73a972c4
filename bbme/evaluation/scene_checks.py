"""Validation of scene parameters: each check names the parameter, what was expected and what came."""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["check_number", "check_choice", "check_colour", "check_bool", "check_tuple_of"]


def check_number(name: str, value, *, minimum: float | None = None, maximum: float | None = None,
                 above: float | None = None) -> float:
    """Return ``value`` as a finite ``float`` in range, or raise naming ``name``.

    ``minimum``/``maximum`` are inclusive bounds, ``above`` an exclusive lower bound.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    if above is not None and value <= above:
        raise ValueError(f"{name} must be > {above}, got {value}")
    if maximum is not None and value > maximum:
        raise ValueError(f"{name} must be <= {maximum}, got {value}")
    return value


def check_choice(name: str, value, choices) -> str:
    """Return ``value`` if it is one of ``choices`` (strings), else raise listing them."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, one of {sorted(choices)}, got {type(value).__name__} {value!r}")
    if value not in choices:
        raise ValueError(f"{name} must be one of {sorted(choices)}, got {value!r}")
    return value


def check_colour(name: str, value) -> tuple[int, int, int]:
    """Return a BGR colour as a tuple of three ints in 0..255."""
    if not isinstance(value, (tuple, list)) or len(value) != 3:
        raise TypeError(f"{name} must be a (blue, green, red) tuple of three integers 0..255, got {value!r}")
    out = []
    for channel, component in zip("bgr", value):
        if isinstance(component, (bool, np.bool_)) or not isinstance(component, numbers.Integral):
            raise TypeError(f"{name} must hold integers 0..255, got {type(component).__name__} {component!r} "
                            f"for {channel}")
        if not 0 <= int(component) <= 255:
            raise ValueError(f"{name} must hold integers 0..255, got {component} for {channel}")
        out.append(int(component))
    return tuple(out)


def check_bool(name: str, value) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {type(value).__name__} {value!r}")
    return bool(value)


def check_tuple_of(name: str, value, kind: type) -> tuple:
    """Return ``value`` as a tuple whose items are all ``kind`` instances."""
    if not isinstance(value, (tuple, list)):
        raise TypeError(f"{name} must be a tuple of {kind.__name__}, got {type(value).__name__}")
    for i, item in enumerate(value):
        if not isinstance(item, kind):
            raise TypeError(f"{name}[{i}] must be a {kind.__name__}, got {type(item).__name__}")
    return tuple(value)
