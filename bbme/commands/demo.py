"""``bbme demo``: run the detector on a generated clip and write the annotated video, panels and JSON.

The clip is a :class:`bbme.synthetic.SyntheticClip`: a textured scene seen
by a panning camera with two people walking in. Nothing needs to be
downloaded.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..synthetic import SyntheticClip
from ..video import IterableSource, quiet_opencv
from .detect import (add_detector_arguments, detector_or_error, error, run_pipeline,
                     steering_options_valid)

DEMO_FPS = 25.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out-dir", default="bbme-demo", metavar="DIR",
                        help="where to write demo.mp4, panels.mp4 and demo.jsonl (created; default ./bbme-demo)")
    parser.add_argument("--frames", type=int, default=75, metavar="N", help="frames to generate (75)")
    parser.add_argument("--width", type=int, default=640, help="frame width (640)")
    parser.add_argument("--height", type=int, default=480, help="frame height (480)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the generated scene (0)")
    parser.add_argument("--no-progress", action="store_true", help="never show the progress bar")
    add_detector_arguments(parser)


def run(args: argparse.Namespace) -> int:
    quiet_opencv()
    if args.frames < 2:
        error(f"--frames must be >= 2 (detection compares consecutive frames), got {args.frames}")
        return 2
    try:
        clip = SyntheticClip(args.frames, height=args.height, width=args.width, seed=args.seed)
    except (TypeError, ValueError) as exc:
        error(f"--{str(exc)}")
        return 2
    if not steering_options_valid(args):
        return 2
    out_dir = Path(args.out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        error(f"cannot create the output folder {out_dir}: {exc.strerror or exc}")
        return 1
    detector = detector_or_error(args, maps=True, fps=DEMO_FPS)
    if isinstance(detector, int):
        return detector
    args.out = str(out_dir / "demo.mp4")
    args.panels = str(out_dir / "panels.mp4")
    args.json = str(out_dir / "demo.jsonl")
    args.fps = DEMO_FPS
    args.max_frames = None
    source = IterableSource(clip, name="generated clip", fps=DEMO_FPS)
    print(f"bbme demo: {args.frames} generated {args.width}x{args.height} frames "
          f"(a panning camera, two people walking in)", flush=True)
    status = run_pipeline(source, detector, args, input_name="generated clip")
    if status == 0:
        print(f"bbme demo: annotated video  {args.out}")
        print(f"bbme demo: Fig. 3 panels    {args.panels}")
        print(f"bbme demo: per-frame JSON   {args.json}")
    return status
