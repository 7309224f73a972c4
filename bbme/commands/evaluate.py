"""``bbme evaluate [SEQUENCE ...]``: score detector configurations against ground truth.

What runs: the SEQUENCEs named (MOTChallenge folders, OTB folders, DAVIS
sequences, or a video or image folder with its ``.gt.txt`` beside it; see
docs/EVALUATION.md); the generated suite ``--generated small|standard``;
the annotated real clips of the data folder (``--data DIR`` or
``$BBME_DATA``) with ``--all`` or ``--data``. With none of these, the small
generated suite. ``--all`` is the standard generated suite and every real
clip (with no data folder it runs the generated suite only and says so).

Outputs: the table of overall numbers per configuration on stdout (and one
row per sequence with ``--per-sequence``), ``--json`` everything including
every frame's record, ``--markdown`` the tables, ``--timelines`` one PNG per
sequence; ``--losses`` adds where the missed true boxes went. Exit status:
0 done; 1 an input or output failed (one ``bbme: ...`` line on stderr;
nothing is written); 2 bad arguments; 130 interrupted by Ctrl-C (nothing is
written).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from pathlib import Path

from ..backends import BackendUnavailableError
from ..evaluation import report
from ..evaluation.configs import (CONFIGURATIONS, DEFAULT_SELECTION, parse_configuration, resolve_configurations,
                                  with_backend)
from ..evaluation.groundtruth import GroundTruthError
from ..evaluation.real import CATALOGUE, DATA_ENVIRONMENT, data_folder, present_clips, real_sequences
from ..evaluation.recordings import load_sequence
from ..evaluation.runner import evaluate, first_frames
from ..evaluation.timeline import write_timelines
from ..steering import steer
from ..video import InputError, quiet_opencv

SUITES = ("small", "standard")
EPILOG = ("Exit status: 0 done; 1 an input or an output failed (nothing is written); 2 bad arguments; "
          "130 interrupted by Ctrl-C (nothing is written). Formats and metrics: docs/EVALUATION.md.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.add_argument("sequences", nargs="*", metavar="SEQUENCE",
                        help="a MOTChallenge or OTB folder, a DAVIS sequence folder, or a video or image folder "
                             "with NAME.gt.txt beside it")
    group = parser.add_argument_group("what runs")
    group.add_argument("--config", action="append", metavar="NAME[:FIELD=VALUE,...]",
                       help=f"a configuration, repeatable: {', '.join(CONFIGURATIONS)} "
                            f"(default: {', '.join(DEFAULT_SELECTION)}); after a colon, preset settings "
                            f"changed, e.g. default:spreads=2.5,max_vertical=none")
    group.add_argument("--generated", choices=SUITES, help="a generated suite (default: small, when nothing else runs)")
    group.add_argument("--seed", type=int, default=0, help="seed of the generated suite (0)")
    group.add_argument("--data", metavar="DIR",
                       help=f"the folder of annotated real clips: naming it runs them (--all uses "
                            f"${DATA_ENVIRONMENT} when --data is not given)")
    group.add_argument("--all", action="store_true",
                       help="everything: the standard generated suite and every real clip of the data folder")
    group.add_argument("--max-frames", type=int, metavar="N", help="only the first N frames of each sequence")
    group.add_argument("--backend", default=None,
                       help="backend for the configurations that name none (default: 'auto')")
    group.add_argument("--list", action="store_true", help="list the configurations and real clips, and exit")
    group = parser.add_argument_group("scoring")
    group.add_argument("--path-width", type=float, default=0.3, metavar="F",
                       help="fraction of the image width the robot needs to pass (0.3)")
    group.add_argument("--margin", type=float, default=0.0, metavar="F",
                       help="clearance added to each side of every obstacle, fraction of the width (0)")
    group = parser.add_argument_group("outputs")
    group.add_argument("--json", metavar="FILE", help="everything, every frame's record included, as JSON")
    group.add_argument("--markdown", metavar="FILE", help="the tables as Markdown")
    group.add_argument("--timelines", metavar="DIR", help="one timeline PNG per sequence (timeline-NAME.png)")
    group.add_argument("--per-sequence", action="store_true", help="also print one row per sequence")
    group.add_argument("--losses", action="store_true",
                       help="also print where the true boxes went: the first stage that did not carry each on "
                            "(the detectors then return their block maps, which costs some fps)")
    group.add_argument("--no-progress", action="store_true",
                       help="never show the progress bar (shown only on a terminal otherwise)")


class _Failure(Exception):
    """One line for stderr, and the exit status."""

    def __init__(self, message: str, status: int):
        super().__init__(message)
        self.status = status


def error(message: str) -> None:
    print(f"bbme: {message}", file=sys.stderr, flush=True)


def _listing() -> str:
    lines = ["configurations:"]
    width = max(len(name) for name in CONFIGURATIONS)
    lines += [f"  {c.name:<{width}} {c.description}" for c in CONFIGURATIONS.values()]
    lines += ["real clips (with --all or --data):"]
    lines += [f"  {c.name:<14} {c.camera:<7} {c.label:<12} {c.what}" for c in CATALOGUE]
    return "\n".join(lines)


def _check_arguments(args) -> None:
    if args.max_frames is not None and args.max_frames < 2:
        raise _Failure(f"--max-frames must be >= 2 (detection compares consecutive frames), got {args.max_frames}", 2)
    try:
        steer([], 1, path_width=args.path_width, margin=args.margin)
    except (TypeError, ValueError) as exc:
        raise _Failure("--" + str(exc).replace("_", "-", 1), 2) from None
    for name in args.config or ():
        try:
            parse_configuration(name)
        except (TypeError, ValueError) as exc:
            raise _Failure(f"--config: {exc}", 2) from None
    if args.config and len(set(args.config)) != len(args.config):
        raise _Failure(f"--config names a configuration twice: {args.config}", 2)


def _output_paths(args) -> list[tuple[str, Path]]:
    return [(option, Path(value)) for option, value in (("--json", args.json), ("--markdown", args.markdown),
                                                        ("--timelines", args.timelines)) if value]


def _check_outputs(args) -> None:
    """Before any work: every output can be written, and no two share a path."""
    outputs = _output_paths(args)
    for option, path in outputs:
        parent = path.parent if str(path.parent) else Path(".")
        if not parent.is_dir():
            raise _Failure(f"cannot write {path} ({option}): folder {parent} does not exist", 1)
        if option == "--timelines":
            if path.exists() and not path.is_dir():
                raise _Failure(f"cannot write timelines into {path}: it is a file, not a folder", 1)
        elif path.is_dir():
            raise _Failure(f"cannot write {path} ({option}): it is a folder", 1)
        if not os.access(path if path.exists() else parent, os.W_OK):
            raise _Failure(f"cannot write {path} ({option}): permission denied", 1)
    resolved = [p.resolve() for _, p in outputs]
    if len(set(resolved)) != len(resolved):
        raise _Failure("--json, --markdown and --timelines must name different paths", 1)


def _check_not_inputs(args, sequences) -> None:
    """No output may be an input: a truth file, a video, or (for timelines) inside an image folder."""
    inputs = [Path(s.info[key]).resolve() for s in sequences for key in ("frames_path", "truth_path")
              if isinstance(s.info.get(key), str)]
    for option, path in _output_paths(args):
        target = path.resolve()
        for source in inputs:
            if target == source or (option == "--timelines" and source.is_dir() and target.is_relative_to(source)):
                raise _Failure(f"{option} {path} would overwrite an input ({source}); choose another path", 1)


def _generated(name: str, seed: int):
    try:
        scenes = importlib.import_module("bbme.evaluation.scenes")
    except ModuleNotFoundError as exc:
        if exc.name != "bbme.evaluation.scenes":
            raise
        raise _Failure("the generated suites need bbme.evaluation.scenes, which this installation lacks; "
                       "name SEQUENCEs or --data instead", 1) from None
    return list(scenes.suite(name, seed=seed))


def _sequences(args) -> list:
    sequences = []
    for spec in args.sequences:
        try:
            sequences.append(load_sequence(spec))
        except (GroundTruthError, InputError) as exc:
            raise _Failure(str(exc), 1) from None
    suite = args.generated or ("standard" if args.all else None)
    if suite is None and not args.sequences and not args.all and args.data is None:
        suite = "small"
    if suite:
        sequences.extend(_generated(suite, args.seed))
    if args.all or args.data is not None:
        try:
            data = data_folder(args.data)
        except ValueError as exc:
            raise _Failure(f"--{exc}" if args.data is not None else str(exc), 1) from None
        if data is None:
            error(f"no data folder (--data DIR or ${DATA_ENVIRONMENT}): --all runs the generated suite only")
        else:
            present = present_clips(data)
            absent = [clip.name for clip in CATALOGUE if clip.name not in present]
            if absent:
                error(f"the data folder {data} lacks {len(absent)} of the real clips ({', '.join(absent)}); "
                      f"running the {len(present)} it holds")
            try:
                sequences.extend(real_sequences(data, names=present))
            except (GroundTruthError, InputError) as exc:
                raise _Failure(str(exc), 1) from None
    if not sequences:
        raise _Failure("nothing to evaluate: no SEQUENCE, generated suite or real clip", 1)
    if args.max_frames is not None:
        sequences = [first_frames(s, args.max_frames) for s in sequences]
    names = [s.name for s in sequences]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise _Failure(f"two sequences are named {twice[0]!r}; rename one (a MOTChallenge folder's seqinfo.ini "
                       f"name, or the folder)", 1)
    return sequences


def _write(args, evaluation) -> list[str]:
    written = []
    try:
        if args.json:
            evaluation.write_json(args.json)
            written.append(f"{args.json} (JSON)")
        if args.markdown:
            path = Path(args.markdown)
            partial = path.with_name(f".{path.name}.part")
            partial.write_text(report.markdown(evaluation, per_sequence=True), encoding="utf-8")
            partial.replace(path)
            written.append(f"{args.markdown} (Markdown)")
        if args.timelines:
            files = write_timelines(evaluation, args.timelines)
            written.append(f"{len(files)} timelines in {args.timelines}")
    except OSError as exc:
        raise _Failure(f"cannot write {getattr(exc, 'filename', None) or 'an output'}: "
                       f"{exc.strerror or exc}", 1) from None
    return written


def _run(args) -> int:
    if args.list:
        print(_listing())
        return 0
    _check_arguments(args)
    _check_outputs(args)
    sequences = _sequences(args)
    _check_not_inputs(args, sequences)
    configurations = with_backend(resolve_configurations(args.config or DEFAULT_SELECTION), args.backend)
    try:
        evaluation = evaluate(configurations, sequences, path_width=args.path_width, margin=args.margin,
                              progress=not args.no_progress and sys.stderr.isatty(), losses=args.losses)
    except BackendUnavailableError as exc:
        raise _Failure(str(exc), 1) from None
    except (GroundTruthError, InputError) as exc:
        raise _Failure(str(exc), 1) from None
    except (TypeError, ValueError) as exc:
        message = str(exc)
        raise _Failure(message.replace("backend ", "--backend ", 1) if args.backend else message, 2) from None
    print(report.overall_table(evaluation))
    if args.losses:
        print()
        print(report.losses_table(evaluation))
    if args.per_sequence:
        print()
        print(report.sequence_table(evaluation))
    written = _write(args, evaluation)
    if written:
        print("bbme: wrote " + ", ".join(written))
    return 0


def run(args: argparse.Namespace) -> int:
    quiet_opencv()
    shown: set[str] = set()

    def show(message, *_):
        # Each distinct warning once, as one line (a fresh detector per run would repeat it).
        text = str(message)
        text = text[len("bbme: "):] if text.startswith("bbme: ") else text
        if text not in shown:
            shown.add(text)
            error(f"warning: {text}")

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = show
        try:
            return _run(args)
        except _Failure as failure:
            error(str(failure))
            return failure.status
