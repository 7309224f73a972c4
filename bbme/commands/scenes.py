"""``bbme scenes DIR``: write a suite of generated sequences with ground truth, one folder each.

Each sequence goes to ``DIR/<name>/`` in the MOTChallenge layout with motion
labels (``docs/SCENES.md``); ``--sheets`` adds ``DIR/<name>.png``, a strip of
frames with the truth boxes drawn. ``--list`` only names the sequences.

Exit status: 0 when everything was written; 1 when a folder already holds a
sequence (without ``--overwrite``) or cannot be written; 2 for bad arguments.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
from tqdm import tqdm

from ..evaluation.scenes import SUITES, contact_sheet, suite, write_sequence
from .detect import error


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("out_dir", metavar="DIR", nargs="?", default=None,
                        help="folder for one sub-folder per sequence (created; not needed with --list)")
    parser.add_argument("--suite", choices=sorted(SUITES), default="small",
                        help="which suite: " + "; ".join(f"{k}: {v}" for k, v in SUITES.items()) + " (small)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the suite's draws (0)")
    parser.add_argument("--width", type=int, default=None, help="frame width (the suite's own)")
    parser.add_argument("--height", type=int, default=None, help="frame height (the suite's own)")
    parser.add_argument("--frames", type=int, default=None, help="frames per sequence (the suite's own)")
    parser.add_argument("--only", metavar="TEXT", default=None, help="only the sequences whose name contains TEXT")
    parser.add_argument("--png", action="store_true", help="write frames as PNG (lossless) instead of JPEG")
    parser.add_argument("--sheets", action="store_true", help="also write DIR/<name>.png, a contact sheet")
    parser.add_argument("--overwrite", action="store_true", help="replace sequences already written in DIR")
    parser.add_argument("--list", action="store_true", help="list the sequences and write nothing")
    parser.add_argument("--no-progress", action="store_true", help="never show the progress bar")


def run(args: argparse.Namespace) -> int:
    try:
        sequences = suite(args.suite, seed=args.seed, width=args.width, height=args.height, frames=args.frames)
    except (TypeError, ValueError) as exc:
        error(f"--{exc}")
        return 2
    if args.only is not None:
        sequences = [s for s in sequences if args.only in s.name]
        if not sequences:
            error(f"--only {args.only!r} matches no sequence of the {args.suite!r} suite")
            return 2
    if args.list:
        for seq in sequences:
            walkers = sum(w.get("visible", True) for w in seq.info["spec"]["walkers"])
            print(f"{seq.name}  camera={seq.camera}  frames={seq.frame_count}  walkers={walkers}")
        return 0
    if args.out_dir is None:
        error("DIR is needed to write the sequences (or --list to name them)")
        return 2
    out_dir = Path(args.out_dir)
    if not args.overwrite:
        # Before any work: never replace what an earlier run wrote.
        taken = [s.name for s in sequences if (out_dir / s.name).exists() or
                 (args.sheets and (out_dir / f"{s.name}.png").exists())]
        if taken:
            error(f"{out_dir} already holds {taken[0]}" + (f" and {len(taken) - 1} more" if len(taken) > 1 else "")
                  + "; pass --overwrite to replace them")
            return 1
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        error(f"cannot create the output folder {out_dir}: {exc.strerror or exc}")
        return 1
    bar = tqdm(sequences, unit="seq", disable=args.no_progress or None)
    for seq in bar:
        bar.set_postfix_str(seq.name)
        try:
            folder = write_sequence(seq, out_dir / seq.name, image_format="png" if args.png else "jpg",
                                    overwrite=args.overwrite)
            if args.sheets:
                sheet = out_dir / f"{seq.name}.png"
                if not cv2.imwrite(str(sheet), contact_sheet(seq, count=min(4, seq.frame_count))):
                    raise OSError(f"could not write {sheet}")
        except (OSError, FileExistsError) as exc:
            bar.close()
            error(str(exc))
            return 1
        boxes = sum(len(seq.boxes(i)) for i in range(seq.frame_count))
        tqdm.write(f"{folder}: {seq.frame_count} frames, {boxes} truth boxes, camera {seq.camera}")
    return 0
