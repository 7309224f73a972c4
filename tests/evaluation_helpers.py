"""Short generated sequences with exact truth for the evaluation tests (from bbme.synthetic)."""

from __future__ import annotations

from bbme.evaluation.sequence import Sequence, TruthBox
from bbme.synthetic import SyntheticClip, Walker


def clip_sequence(name: str, *, frames: int = 10, height: int = 240, width: int = 320, pan: int = 2,
                  walkers=None, seed: int = 0, fps: float = 24.0, camera: str = "pan",
                  labels=("approaching", "crossing")) -> Sequence:
    """A :class:`~bbme.synthetic.SyntheticClip` as a generated Sequence; walker k is track k + 1."""
    clip = SyntheticClip(frames, height=height, width=width, pan=pan, walkers=walkers, seed=seed)
    truth = {}
    for i in range(frames):
        boxes = []
        # Unclipped boxes keep walker k at position k, so its track id is stable when others leave.
        for k, box in enumerate(clip._unclipped_boxes(i)):
            x0, y0, x1, y1 = max(box[0], 0), max(box[1], 0), min(box[2], width), min(box[3], height)
            if x1 > x0 and y1 > y0:
                boxes.append(TruthBox(k + 1, x0, y0, x1, y1, labels[k] if k < len(labels) else ""))
        if boxes:
            truth[i] = boxes
    return Sequence(name=name, frames=lambda: iter(clip), frame_count=frames, fps=fps, truth=truth,
                    kind="generated", camera=camera, info={"seed": seed, "pan": pan})


def empty_sequence(name: str, *, frames: int = 8, height: int = 120, width: int = 160, pan: int = 2,
                   seed: int = 5) -> Sequence:
    """A walker-free generated Sequence: no truth in any frame."""
    clip = SyntheticClip(frames, height=height, width=width, pan=pan, walkers=(), seed=seed)
    return Sequence(name=name, frames=lambda: iter(clip), frame_count=frames, fps=24.0, truth={},
                    kind="generated", camera="pan" if pan else "static")


__all__ = ["clip_sequence", "empty_sequence", "Walker"]
