"""One frame through the host stages a preset names: from the device's maps to obstacles and a decision."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import reference
from ..params import Geometry, Params
from ..presets import Preset
from ..result import Obstacle, StepOutputs
from ..steering import Steering
from .change import camera_still, changed_blocks, moving_changed_blocks
from .confidence import confident_blocks
from .egomotion import BackgroundModel, fit_background
from .hysteresis import SteeringFilter
from .moving import moving_blocks
from .regions import moving_regions
from .tracking import Track, Tracker

__all__ = ["FrameFindings", "HostStages"]


@dataclass
class FrameFindings:
    """What the host stages found in one frame of one stream."""

    mask: np.ndarray | None
    projection: np.ndarray
    column_top: np.ndarray
    column_bottom: np.ndarray
    detections: list[Obstacle]
    obstacles: list[Obstacle]
    steering: Steering
    valid: np.ndarray | None = None
    background: BackgroundModel | None = None
    tracks: list[Track] | None = None


class HostStages:
    """The host stages of ``preset`` for ``streams`` streams of one geometry, with each stream's memory.

    Parameters
    ----------
    preset : Preset
    params : Params
    geometry : Geometry
    streams : int
    fps : float or None
        Frame rate, for times to contact in seconds.
    path_width, margin : float
        Steering settings (see :func:`bbme.steer`).
    """

    def __init__(self, preset: Preset, params: Params, geometry: Geometry, *, streams: int, fps: float | None,
                 path_width: float, margin: float):
        self.preset, self.params, self.geometry = preset, params, geometry
        self.path_width, self.margin = path_width, margin
        cell = geometry.block_size * geometry.scale
        self._trackers = [
            Tracker(cell=cell, confirm_hits=preset.confirm_hits, confirm_window=preset.confirm_window,
                    max_misses=preset.max_misses, min_iou=preset.min_iou, fps=fps,
                    extent=geometry.grid_width * cell)
            for _ in range(streams)] if preset.tracking else None
        self._filters = [
            SteeringFilter(hold=preset.hold, path_width=path_width, margin=margin, stop_ttc_s=preset.stop_ttc_s,
                           stop_ttc_frames=preset.stop_ttc_frames)
            for _ in range(streams)]

    def reset(self) -> None:
        for tracker in self._trackers or ():
            tracker.reset()
        for f in self._filters:
            f.reset()

    def __call__(self, out: StepOutputs, stream: int) -> FrameFindings:
        p, g = self.preset, self.geometry
        valid = model = None
        if not p.confidence:
            # The paper's steps 5-8 as the device computed them.
            mask, projection, top, bottom = out.mask, out.projection, out.column_top, out.column_bottom
        else:
            still = None
            if p.vertical_distinctness or p.change_spreads is not None or p.moving_change_spreads is not None:
                still = camera_still(out.motion, out.texture, geometry=g, min_texture=p.min_texture)
            # The rows of a still camera's frames do not slide: the vertical test is for a moving one.
            valid = confident_blocks(out.motion, out.cost, out.second, out.texture, out.vertical_texture,
                                     geometry=g, uniqueness=p.uniqueness, distinctness=p.distinctness,
                                     min_texture=p.min_texture,
                                     vertical_distinctness=0 if still else p.vertical_distinctness)
            if p.background == "fit":
                model = fit_background(out.motion, valid, min_blocks=p.min_fit_blocks,
                                       spread_floor=p.spread_floor, max_terms=p.fit_terms, balance=p.fit_balance)
                mask = moving_blocks(out.motion, valid, model, geometry=g, spreads=p.spreads,
                                     min_residual=p.min_residual, max_vertical=p.max_vertical)
                if p.change_spreads is not None:
                    mask |= changed_blocks(out.motion, out.cost, out.texture, geometry=g,
                                           spreads=p.change_spreads, min_texture=p.min_texture, still=still)
                if p.moving_change_spreads is not None and not still:
                    mask |= moving_changed_blocks(out.motion, out.cost, out.texture, out.vertical_texture, valid,
                                                  model, geometry=g, spreads=p.moving_change_spreads,
                                                  max_vertical=p.max_vertical)
            else:
                magnitude = np.abs(out.motion)
                peak = reference.peak_threshold(reference.histogram(magnitude[valid], g.search_range))
                mask = valid & (magnitude > peak)
            projection = mask.sum(axis=0).astype(np.int32)
            top, bottom = reference.column_extents(mask)
        if p.obstacles == "regions":
            detections = moving_regions(mask, block_size=g.block_size, scale=g.scale,
                                        min_blocks=p.min_region_blocks, bridge=p.region_bridge)
        else:
            detections = reference.find_obstacles(projection, top, bottom, block_size=g.block_size, scale=g.scale,
                                                   min_column_blocks=self.params.min_column_blocks)
        tracks = None
        obstacles = detections
        if self._trackers is not None:
            tracks = self._trackers[stream].update(detections)
            obstacles = sorted((t.box for t in tracks if t.confirmed), key=lambda o: (-o.area, o.x0))
        steering = self._filters[stream].update(obstacles, tracks or [], g.width)
        return FrameFindings(mask=mask, projection=projection, column_top=top, column_bottom=bottom,
                             detections=detections, obstacles=obstacles, steering=steering, valid=valid,
                             background=model, tracks=tracks)
