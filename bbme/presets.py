"""Named detector presets: which stages of ``docs/ALGORITHM.md`` a detector runs, with their settings.

``paper`` is Kim & Do's rule exactly (steps 1-9: the histogram peak is the
background, faster blocks are obstacles, judged frame by frame). ``default``
adds the stages that make it hold up on a moving robot (step 3b and steps
10-15): the previous frame registered vertically before the search, match
confidence, a robust ego-motion model, moving blocks in both directions,
regions, tracking, and steering with hysteresis. ``docs/QUALITY.md`` measures
both; every default below says why it is what it is.

A preset is a frozen dataclass: make a variant with
``dataclasses.replace(bbme.PRESETS["default"], uniqueness=10)`` and pass it as
``Detector(preset=...)``, or name it as text, ``Detector(preset="default:uniqueness=10")``
(:func:`resolve_preset`), which the command line and the ROS node take too.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields, replace

from .params import MAX_VERTICAL_RANGE, check_int
from .stages.egomotion import ORDERS

__all__ = ["Preset", "PRESETS", "DEFAULT_PRESET", "resolve_preset", "with_settings"]

BACKGROUNDS = ("peak", "fit")
OBSTACLE_RULES = ("columns", "regions")


@dataclass(frozen=True)
class Preset:
    """The stages a detector runs and their settings.

    Attributes
    ----------
    name, description : str
    confidence : bool
        Compute match confidence (steps 4b, 4c, 10); blocks that fail it
        neither vote for the background nor count as moving.
    baseline_s : float or None
        Time between the two frames compared: each frame is compared with
        the one ``round(fps * baseline_s)`` frames before it (at least one);
        ``None``, or a detector without a frame rate, compares consecutive
        frames, as the paper does.
    vertical_range : int
        Largest shift, in processed rows, of the vertical registration of
        the previous frame before the search (``docs/ALGORITHM.md`` step 3b:
        a camera that nods moves every row alike); 0 leaves it out.
    uniqueness : int
        Percent by which every candidate more than a pixel from the winner
        must be worse than the winner (StereoBM's ``uniquenessRatio``).
    distinctness : int
        Percent of the block's texture (its SAD against itself shifted by a
        pixel) by which every candidate more than a pixel from the winner
        must be worse than the winner.
    vertical_distinctness : int
        While the camera moves, percent of the block's vertical texture (its
        SAD against itself shifted by a row) by which every candidate more
        than a pixel from the winner must be worse than the winner: what a
        vertical slide of that fraction of a pixel would change the cost by
        (``docs/ALGORITHM.md`` step 10); 0 leaves the test out.
    min_texture : int
        Mean absolute horizontal gradient, grey levels, a block needs.
    background : str
        ``"peak"``: the histogram peak of ``|motion|`` (the paper); ``"fit"``:
        the robust pseudo-perspective fit of step 11.
    fit_terms : int
        1, 3 or 5 terms of the background model.
    fit_balance : int
        0: every confident block counts the same in the fit; ``n``: the grid
        is cut into ``n`` x ``n`` cells, each occupied cell counting the same
        (``docs/ALGORITHM.md`` step 11). The default preset's 3, thirds across
        and down, keeps a textured walker to the few cells it covers, so that
        plain walls around it still say how the background moves; 2, 4 and 6
        were measured beside it (``docs/QUALITY.md``).
    min_fit_blocks : int
        Confident blocks a fit needs; with fewer, nothing is moving.
    spread_floor : float
        Smallest spread of the background's residuals, pixels.
    spreads : float
        Robust standard deviations a moving block departs from the background by.
    min_residual : float
        Pixels a moving block departs from the background by, at least.
    max_vertical : float or None
        Blocks that the fitted camera motion moves vertically by more than
        this many pixels are not judged (``docs/ALGORITHM.md`` step 12);
        ``None``: every block is.
    change_spreads : float or None
        While the camera stands still, a textured block found in place whose
        cost exceeds the median by this many robust standard deviations has
        changed and counts as moving (``docs/ALGORITHM.md`` step 12b);
        ``None``: no block does.
    moving_change_spreads : float or None
        While the camera moves, a confident block found moving with the
        background whose cost per unit of texture exceeds the median by this
        many robust standard deviations has changed and counts as moving
        (``docs/ALGORITHM.md`` step 12c); ``None``: no block does.
    obstacles : str
        ``"columns"``: the paper's vertical projection (step 9); ``"regions"``:
        connected groups of moving blocks (step 13).
    min_region_blocks : int
        Moving blocks a region needs to be an obstacle.
    region_bridge : int
        Blocks of gap a region spans.
    tracking : bool
        Follow obstacles over frames (step 14); only confirmed tracks are
        reported as obstacles.
    confirm_hits, confirm_window : int
        Detections within the last frames that confirm a track.
    max_misses : int
        Frames a confirmed track is kept without a detection.
    min_iou : float
        Overlap of a detection with a track's predicted box that continues it.
    hold : int
        Frames a new steering decision must persist (1: every frame's own).
    stop_ttc_s, stop_ttc_frames : float
        A confirmed track ahead closer than this in time stops the robot at once.
    """

    name: str
    description: str
    confidence: bool = False
    baseline_s: float | None = None
    vertical_range: int = 0
    uniqueness: int = 15
    distinctness: int = 50
    vertical_distinctness: int = 0
    min_texture: int = 2
    background: str = "peak"
    fit_terms: int = 5
    fit_balance: int = 0
    min_fit_blocks: int = 20
    spread_floor: float = 0.5
    spreads: float = 3.0
    min_residual: float = 1.5
    max_vertical: float | None = None
    change_spreads: float | None = None
    moving_change_spreads: float | None = None
    obstacles: str = "columns"
    min_region_blocks: int = 8
    region_bridge: int = 1
    tracking: bool = False
    confirm_hits: int = 3
    confirm_window: int = 5
    max_misses: int = 5
    min_iou: float = 0.1
    hold: int = 1
    stop_ttc_s: float = 1.0
    stop_ttc_frames: float = 15.0

    def __post_init__(self) -> None:
        for name in ("uniqueness", "distinctness", "vertical_distinctness", "min_texture", "min_fit_blocks",
                     "region_bridge", "fit_balance"):
            check_int(name, getattr(self, name), minimum=0)
        check_int("vertical_range", self.vertical_range, minimum=0, maximum=MAX_VERTICAL_RANGE)
        for name in ("min_region_blocks", "confirm_hits", "confirm_window", "hold"):
            check_int(name, getattr(self, name), minimum=1)
        check_int("max_misses", self.max_misses, minimum=0)
        if self.fit_terms not in ORDERS or isinstance(self.fit_terms, bool):
            raise ValueError(f"fit_terms must be one of {list(ORDERS)}, got {self.fit_terms!r}")
        if self.confirm_hits > self.confirm_window:
            raise ValueError(f"confirm_hits must be <= confirm_window ({self.confirm_window}), "
                             f"got {self.confirm_hits}")
        if self.baseline_s is not None and (isinstance(self.baseline_s, bool)
                                            or not isinstance(self.baseline_s, numbers.Real)
                                            or not math.isfinite(self.baseline_s) or self.baseline_s <= 0):
            raise ValueError(f"baseline_s must be None or a positive number of seconds, got {self.baseline_s!r}")
        for name in ("spread_floor", "spreads", "min_residual", "min_iou", "stop_ttc_s", "stop_ttc_frames"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) \
                    or value < 0:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        for name in ("max_vertical", "change_spreads", "moving_change_spreads"):
            value = getattr(self, name)
            if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)
                                      or not math.isfinite(value) or value < 0):
                raise ValueError(f"{name} must be None or a finite number >= 0, got {value!r}")
        for name, allowed in (("background", BACKGROUNDS), ("obstacles", OBSTACLE_RULES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {list(allowed)}, got {getattr(self, name)!r}")
        if self.background == "fit" and not self.confidence:
            raise ValueError("background='fit' needs confidence=True: the fit uses only confident blocks")
        if self.vertical_distinctness and not self.confidence:
            raise ValueError("vertical_distinctness needs confidence=True: it is one of the confidence tests")
        if self.change_spreads is not None and self.background != "fit":
            raise ValueError("change_spreads needs background='fit': its changed blocks join step 12's moving ones")
        if self.moving_change_spreads is not None and self.background != "fit":
            raise ValueError("moving_change_spreads needs background='fit': it compares blocks with the fitted "
                             "background's motion")
        if self.obstacles == "regions" and not self.confidence:
            raise ValueError("obstacles='regions' needs confidence=True: without it the mask stays on the device")

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def frame_gap(self, fps: float | None) -> int:
        """Frames between the two frames compared at ``fps`` (see ``baseline_s``)."""
        if self.baseline_s is None or fps is None:
            return 1
        return max(1, math.floor(fps * self.baseline_s + 0.5))


PRESETS: dict[str, Preset] = {
    "paper": Preset(
        "paper", "Kim & Do's rule: the histogram peak is the background, faster blocks are obstacles, "
                 "each frame judged alone"),
    "default": Preset(
        "default", "vertical registration, match confidence, a robust ego-motion fit, moving blocks either "
                   "way, changed blocks, regions, tracking and steering with hysteresis",
        confidence=True, baseline_s=0.1, vertical_range=3, vertical_distinctness=50, background="fit",
        fit_balance=3, max_vertical=0.5,
        change_spreads=6.0, moving_change_spreads=6.0, obstacles="regions", min_region_blocks=6, tracking=True,
        hold=5),
}


#: What ``Detector()`` and the command line run when no preset is named.
DEFAULT_PRESET = "default"


def _setting_value(text: str):
    """A setting written as text: ``none``, ``true``/``false``, an int, a float, or else the word itself."""
    word = text.strip()
    if word.lower() == "none":
        return None
    if word.lower() in ("true", "false"):
        return word.lower() == "true"
    for kind in (int, float):
        try:
            return kind(word)
        except ValueError:
            pass
    return word


#: Fields that name a preset rather than tune it.
_NAMING_FIELDS = ("name", "description")


def with_settings(preset: Preset, settings: str, *, name: str | None = None) -> Preset:
    """``preset`` with the fields that ``settings`` (``"FIELD=VALUE,FIELD=VALUE"``) give replaced.

    Values are numbers, ``true``/``false``, ``none`` or words; an int is
    accepted where the field holds a float. The result is named ``name``
    (default ``"<preset's name>:<settings>"``) and checked as any preset is.

    Raises
    ------
    ValueError
        A malformed setting, a field that is not a setting, one set twice, or
        a value the preset refuses.
    TypeError
        A value of the wrong kind for its field.
    """
    name = f"{preset.name}:{settings}" if name is None else name
    allowed = [f.name for f in fields(Preset) if f.name not in _NAMING_FIELDS]
    changes = {}
    for item in settings.split(","):
        key, equals, value = (part.strip() for part in item.partition("="))
        if not equals or not key:
            raise ValueError(f"preset {name!r}: each setting must be FIELD=VALUE, got {item.strip()!r}")
        if key not in allowed:
            raise ValueError(f"preset {name!r}: {key!r} is not a preset setting; one of {sorted(allowed)}")
        if key in changes:
            raise ValueError(f"preset {name!r}: {key!r} is set twice")
        value = _setting_value(value)
        if isinstance(getattr(preset, key), float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        changes[key] = value
    try:
        return replace(preset, name=name, description=f"{preset.name} with {settings}", **changes)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"preset {name!r}: {exc}") from None


def resolve_preset(preset) -> Preset:
    """A :class:`Preset` from a name in :data:`PRESETS`, a :class:`Preset` itself, or a name with settings
    changed after a colon: ``"default:max_vertical=0.25,hold=8"`` (see :func:`with_settings`)."""
    if isinstance(preset, Preset):
        return preset
    if not isinstance(preset, str):
        raise TypeError(f"preset must be a preset name or a bbme.Preset, got {type(preset).__name__} {preset!r}")
    base, colon, settings = preset.partition(":")
    if base not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)} (with FIELD=VALUE settings after a colon), "
                         f"got {preset!r}")
    return with_settings(PRESETS[base], settings, name=preset) if colon else PRESETS[base]
