"""Named detector presets: which stages of ``docs/ALGORITHM.md`` a detector runs, with their settings."""

from __future__ import annotations

__all__ = ["PRESETS", "check_preset"]

#: name -> one-line description. ``paper`` is Kim & Do's rule exactly (steps 1-9).
PRESETS: dict[str, str] = {
    "paper": "Kim & Do's rule: the histogram peak is the background, faster blocks are obstacles",
}


def check_preset(preset) -> str:
    """Return ``preset`` if it names a preset, else raise naming the known ones."""
    if not isinstance(preset, str):
        raise TypeError(f"preset must be a string, got {type(preset).__name__} {preset!r}")
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {preset!r}")
    return preset
