"""``bbme detect INPUT``: run the detector on a video, an image folder or pattern, or a camera.

Outputs, each optional: ``--out`` the input with obstacle boxes and the
steering decision drawn on it, ``--panels`` the paper's Fig. 3 view of each
frame, ``--json`` one JSON object per frame (``--json -``: on standard
output, everything else then on standard error), ``--serve`` a live view in
the browser (:mod:`bbme.liveview`). Every input frame after the first (which
has nothing to be compared with) appears in every output, in order.

Each JSON line is a :func:`bbme.records.frame_record`: ``frame`` (the input
frame's index, from 1), ``stamp_ns``/``stamp_s`` (the frame's timestamp: a
bag's message time, a file's index / fps, a camera's clock), ``threshold``,
``obstacles``, the steering ``decision``, ``free``, ``target`` and
``offset``, ``time_s`` (the wall time of ``Detector.process`` for that
frame) and ``latency_s`` (from the frame's arrival from the source to its
decision). The detector is warmed up on the first frame beforehand, so
kernel compilation is in no frame's time. The end summary gives the speed,
the latency's p50 and p99 and, when no output file is asked for, the
obstacles per frame and the decisions taken.

Exit status: 0 when the whole input was processed; 1 when the input or an
output failed (one line on stderr says what; whatever was processed before
is written and valid); 2 for bad arguments; 130 when stopped by Ctrl-C
(the frame in progress is finished and the outputs are finalised the same
way; a second Ctrl-C stops at once, still finalising them).

A video is *truncated* when decoding stops before the frame count its
container announces, less a tolerance of ``1 + count // 100`` frames for
containers that estimate the count: the frames decoded are processed and
written, then the command exits with 1. A file that cannot be opened at all
(an mp4 cut before its index, random bytes) is reported before any output
is created.

Outputs never destroy inputs and never look complete before they are (see
:mod:`bbme.outputs`): an output that is an input (by path, link or inode),
or a folder holding one, is refused before anything is opened; each output
is written under a hidden temporary name beside it and moved into place
when the run ends, replacing an earlier file of that name only then. A run
that processed no frame leaves no output (and an earlier one as it was).

``--fallback cpu``: when the device fails mid-stream, detection continues
on a CPU backend from the previous frame, with one warning line, and no
frame is lost (:mod:`bbme.backends.fallback`); without it such a failure
ends the run with 1, naming the backend and the frame.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

from .. import render
from ..backends import BackendUnavailableError
from ..backends.fallback import DeviceFaultError
from ..detector import Detector
from ..presets import DEFAULT_PRESET
from ..records import frame_record
from ..sources.pacing import paced
from ..outputs import check_outputs
from ..steering import steer
from ..video import (FrameSource, InputError, JsonLinesWriter, OutputError, check_output_path, open_source,
                     open_writer, quiet_opencv)
from .decode import add_decode_argument, host_image, open_nvdec_or_error
from .docs import shipped_doc
from .reporting import Stats, StdoutClosed, StdoutJsonLines, progress_bar
from .serve import add_live_view_arguments, live_view_or_none, serve_address_or_error

#: Frame rate of the written videos when the input declares none (image sequences, some cameras).
DEFAULT_FPS = 25.0


# -- arguments --------------------------------------------------------------


def add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of :class:`bbme.Detector` and of :func:`bbme.steer`."""
    group = parser.add_argument_group("detector")
    group.add_argument("--preset", default=DEFAULT_PRESET, metavar="NAME[:FIELD=VALUE,...]",
                       help="which stages run: 'default' (match confidence, ego-motion, tracking, steering with "
                            f"hysteresis) or 'paper' (Kim & Do's rule exactly); {DEFAULT_PRESET!r} if not given. "
                            "Settings of the preset may follow a colon: default:max_vertical=0.25,hold=8 "
                            "(the fields of bbme.Preset)")
    group.add_argument("--backend", default="auto",
                       help="backend name (see 'bbme backends'), or 'auto' for the fastest here (default)")
    group.add_argument("--variant", default=None, help="kernel variant (default: the backend's fastest)")
    group.add_argument("--fallback", choices=["cpu"], default=None,
                       help="if the device fails mid-stream, continue on a CPU backend from the previous "
                            "frame (one warning line) instead of stopping")
    group.add_argument("--block-size", type=int, default=8, metavar="S", help="block side in processed pixels (8)")
    group.add_argument("--search-range", type=int, default=16, metavar="R",
                       help="horizontal search range -R..R in processed pixels (16)")
    group.add_argument("--scale", type=int, default=0,
                       help="integer downscale factor before matching (0: the largest that keeps 320 px across; "
                            "2 for 640x480)")
    group.add_argument("--min-column-blocks", type=int, default=3, metavar="N",
                       help="masked blocks a block column needs to count as obstacle (3)")
    group = parser.add_argument_group(f"steering (the rule: {shipped_doc('STEERING.md')})")
    group.add_argument("--path-width", type=float, default=0.3, metavar="F",
                       help="fraction of the image width the robot needs to pass (0.3)")
    group.add_argument("--margin", type=float, default=0.0, metavar="F",
                       help="clearance added to each side of every obstacle, fraction of the width (0)")


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("outputs")
    group.add_argument("-o", "--out", metavar="FILE.mp4",
                       help="annotated video: boxes, free space and steering decision (or a folder for PNGs)")
    group.add_argument("--panels", metavar="FILE.mp4|DIR",
                       help="the paper's Fig. 3 view per frame, as a video or a folder of PNGs "
                            "(frame_NNNNNN.png; earlier ones there are replaced)")
    group.add_argument("-j", "--json", metavar="FILE.jsonl",
                       help="one JSON object per frame; '-' writes them to standard output (all else to stderr)")
    group.add_argument("--fps", type=float, default=None,
                       help=f"frame rate of written videos (default: the input's, else {DEFAULT_FPS:g})")
    group.add_argument("--no-progress", action="store_true", help="never show the progress bar")
    group.add_argument("-q", "--quiet", action="store_true",
                       help="no progress bar and no end summary (warnings and errors are still printed)")


EPILOG = ("Exit status: 0 done; 1 the input or an output failed (what was processed is still written); "
          "2 bad arguments; 130 interrupted by Ctrl-C (outputs finalised).")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.add_argument("input",
                        help="a video file, a folder of images, a printf pattern of numbered images "
                             "(frames/%%05d.jpg), a camera index (0), or a bag (.mcap, .db3, .bag, "
                             "or a rosbag2 folder)")
    parser.add_argument("--topic", default=None,
                        help="image topic of a bag (default: its only image topic)")
    parser.add_argument("--max-frames", type=int, default=None, metavar="N",
                        help="read at most N input frames (a camera runs until Ctrl-C otherwise)")
    parser.add_argument("--realtime", action="store_true",
                        help="deliver a recording's frames at their recorded pace (by their timestamps)")
    add_decode_argument(parser)
    add_detector_arguments(parser)
    add_output_arguments(parser)
    add_live_view_arguments(parser)


# -- the pipeline -----------------------------------------------------------


def error(message: str) -> None:
    """Print one ``bbme: ...`` line on stderr."""
    print(f"bbme: {message}", file=sys.stderr, flush=True)


_OPTION_NAMES = ("preset", "fps", "block_size", "search_range", "scale", "min_column_blocks", "path_width", "margin",
                 "backend", "variant")


def option_error(exc: Exception) -> None:
    """Print a parameter error in terms of the command line's options (``--block-size``)."""
    message = str(exc)
    for name in _OPTION_NAMES:
        if message.startswith(name + " "):
            message = "--" + name.replace("_", "-") + message[len(name):]
            break
    error(message)


def warning_line(message) -> None:
    """Print a warning as one ``bbme: warning: ...`` line on stderr."""
    message = str(message)
    error(f"warning: {message[len('bbme: '):] if message.startswith('bbme: ') else message}")


@contextmanager
def warnings_as_lines():
    """While inside, every warning shown is one :func:`warning_line` (a device fallback's, for one)."""
    with warnings.catch_warnings():
        warnings.showwarning = lambda message, *rest, **kw: warning_line(message)
        yield


def make_detector(args: argparse.Namespace, *, maps: bool, fps: float | None = None) -> Detector:
    """The detector the options ask for; a fallback warning is printed as one line.

    ``fps`` is the stream's frame rate where known, for times to contact in seconds.
    """
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        detector = Detector(preset=args.preset, block_size=args.block_size, search_range=args.search_range,
                            scale=args.scale, min_column_blocks=args.min_column_blocks, backend=args.backend,
                            variant=args.variant, maps=maps, fps=fps, path_width=args.path_width,
                            margin=args.margin, fallback=getattr(args, "fallback", None))
    for warning in caught:
        warning_line(warning.message)
    return detector


@contextmanager
def stop_on_interrupt():
    """While inside, the first Ctrl-C sets ``flag["stop"]`` (the loop stops after the current
    frame, so every output holds the same frames); a second one raises KeyboardInterrupt.

    Only where Python's own handler is installed (the main thread, SIGINT not ignored).
    """
    flag = {"stop": False}
    if threading.current_thread() is not threading.main_thread() \
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield flag
        return

    def handler(signum, frame):
        if flag["stop"]:
            raise KeyboardInterrupt
        flag["stop"] = True

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield flag
    finally:
        signal.signal(signal.SIGINT, previous)


@contextmanager
def sigint_deferred():
    """Hold Ctrl-C off while outputs are finalised, so they are never left half-written.

    Yields a list that gets one entry per Ctrl-C held off; the caller reports
    the run as interrupted when it is not empty.
    """
    held: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield held
    finally:
        signal.signal(signal.SIGINT, previous)


class Outputs:
    """The requested outputs, written under temporary names and moved into place by :meth:`close`."""

    def __init__(self, *, out: str | None, panels: str | None, json_path: str | None, fps: float,
                 params, tile_width: int = render.TILE_WIDTH):
        self.params = params
        self.tile_width = tile_width
        self.annotated = open_writer(out, fps) if out else None
        self.panels = open_writer(panels, fps) if panels else None
        self.json = json_writer(json_path)

    def write(self, frame, result, steering, record: dict) -> None:
        """Write one frame: its JSON ``record`` first (the decision goes out at once), then the images."""
        index = result.frame_index
        if self.json is not None:
            self.json.write(record)
        if self.annotated is not None:
            self.annotated.write(render.annotate(frame, result, steering), index)
        if self.panels is not None:
            image = render.panels(frame, result, self.params, steering, tile_width=self.tile_width)
            self.panels.write(image, index)

    def close(self) -> None:
        """Finish every output and move it into place; raises the first OutputError after trying all."""
        failed = None
        for writer in (self.annotated, self.panels, self.json):
            if writer is not None:
                try:
                    writer.close()
                except OutputError as exc:
                    failed = failed or exc
        if failed is not None:
            raise failed

    def describe(self) -> list[str]:
        """The outputs written (those that got at least one frame), for the summary line."""
        parts = []
        for writer, what in ((self.annotated, "annotated video"), (self.panels, "panels")):
            if writer is not None and writer.frames_written:
                parts.append(f"{writer.path} ({what}, {writer.frames_written} frames)")
        if self.json is not None and self.json.lines_written:
            parts.append(f"{self.json.path} ({self.json.lines_written} lines)")
        return parts

    @property
    def draws(self) -> bool:
        """Whether an output draws on the frames (and so needs them on the host)."""
        return self.annotated is not None or self.panels is not None

    @property
    def files(self) -> bool:
        """Whether any output goes to a file (JSON on standard output does not count)."""
        return any(w is not None for w in (self.annotated, self.panels)) or isinstance(self.json, JsonLinesWriter)


def json_writer(json_path: str | None):
    """The JSON lines writer for ``--json``: none, standard output for ``-``, else a file."""
    if not json_path:
        return None
    return StdoutJsonLines() if json_path == "-" else JsonLinesWriter(json_path)


def info_stream(args: argparse.Namespace):
    """Where summaries go: standard error when the JSON lines take standard output."""
    return sys.stderr if getattr(args, "json", None) == "-" else sys.stdout


def check_output_paths(args: argparse.Namespace) -> None:
    """Fail before any work if an output cannot be written, is an input, or shares a path with another."""
    for path in (args.out, args.panels):
        if path:
            check_output_path(path)
    if args.json and args.json != "-":
        json_path = Path(args.json)
        parent = json_path.parent if str(json_path.parent) else Path(".")
        if not parent.is_dir():
            raise OutputError(f"cannot write {json_path}: folder {parent} does not exist")
        if json_path.is_dir():
            raise OutputError(f"cannot write {json_path}: it is a folder")
    json_path = None if args.json == "-" else args.json  # standard output is no file
    check_outputs([args.input], {"--out": args.out, "--panels": args.panels, "--json": json_path})


def fps_option_valid(args: argparse.Namespace) -> bool:
    """Check --fps before any work (0, negative, inf and nan cannot time a video), printing why."""
    if args.fps is not None and not (math.isfinite(args.fps) and args.fps > 0):
        error(f"--fps must be a positive number, got {args.fps:g}")
        return False
    return True


def warm_up(detector: Detector, frame) -> None:
    """Run every step once on ``frame`` and start the stream afresh.

    Kernels are compiled or loaded on their first launch; doing that here
    keeps it out of the per-frame times.
    """
    detector.process(frame)
    detector.process(frame)
    detector.reset()


def run_pipeline(source: FrameSource, detector: Detector, args: argparse.Namespace, *,
                 input_name: str, live=None) -> int:
    """Detect on every frame of ``source`` and write the outputs ``args`` asks for.

    ``live``, if given, gets every frame's findings (``publish(frame, result,
    steering, record)``) as soon as they are known. Returns the exit status
    (see the module's docstring) after printing the summary and, on failure,
    one line on stderr.
    """
    quiet = getattr(args, "quiet", False)
    fps = args.fps if args.fps is not None else (source.fps or DEFAULT_FPS)
    try:
        outputs = Outputs(out=args.out, panels=args.panels, json_path=args.json, fps=fps,
                          params=detector.params)
    except OutputError as exc:
        error(str(exc))
        return 1
    total = source.frame_count
    if args.max_frames is not None and (total is None or args.max_frames < total):
        total = args.max_frames
    progress = progress_bar(None if total is None else max(total - 1, 0), enabled=not (args.no_progress or quiet))
    frames = source.frames_with_time()
    if getattr(args, "realtime", False):
        frames = paced(frames, on_missing=lambda: error(f"warning: {input_name} has no timestamps; "
                                                         f"--realtime does not pace it"))
    stats = Stats()
    status, problem = 0, None
    started = time.perf_counter()
    try:
        with stop_on_interrupt() as interrupt, warnings_as_lines():
            for count, (frame, stamp_ns) in enumerate(frames, start=1):
                arrived = time.perf_counter()
                try:
                    if count == 1:
                        warm_up(detector, frame)
                    tick = time.perf_counter()
                    result = detector.process(frame)
                except ValueError as exc:  # e.g. a frame too small for one block
                    raise InputError(f"{input_name}: {exc}") from None
                seconds = time.perf_counter() - tick
                if result is not None:
                    steering = result.steering
                    latency = time.perf_counter() - arrived
                    record = frame_record(result, stamp_ns=stamp_ns, seconds=seconds, latency_s=latency)
                    if outputs.draws or live is not None:
                        frame = host_image(frame)  # a device frame (--decode nvdec) is copied only to be drawn
                    outputs.write(frame, result, steering, record)
                    if live is not None:
                        live.publish(frame, result, steering, record)
                    stats.add(seconds=seconds, latency_s=latency, obstacles=len(result.obstacles),
                              decision=steering.decision)
                    progress.update(1)
                if interrupt["stop"]:
                    raise KeyboardInterrupt
                if args.max_frames is not None and count >= args.max_frames:
                    break
        if source.frames_read < 2:
            status, problem = 1, (f"{input_name} delivered {source.frames_read} frame(s); detection compares "
                                  f"consecutive frames and needs at least 2")
    except (InputError, OutputError, DeviceFaultError) as exc:
        status, problem = 1, str(exc)
    except StdoutClosed as exc:
        problem = f"{exc}; stopped"
    except KeyboardInterrupt:
        status, problem = 130, f"interrupted after {stats.frames} frames"
    finally:
        with sigint_deferred() as held:
            progress.close()
            try:
                outputs.close()
            except OutputError as exc:  # the run's own problem, if any, is told first
                status, problem = 1, "; ".join(filter(None, (problem, str(exc))))
            source.close()
        if held and status != 130:
            status, problem = 130, f"interrupted after {stats.frames} frames"
    elapsed = time.perf_counter() - started
    report_end(stats, detector, outputs, elapsed=elapsed, quiet=quiet, stream=info_stream(args),
               explained=bool(problem))
    if problem:
        error(problem + ("; what was processed is written" if outputs.describe() and stats.frames else ""))
    return status


def report_end(stats: Stats, detector: Detector, outputs: Outputs, *, elapsed: float, quiet: bool, stream,
               explained: bool = False) -> None:
    """The end summary: speed and latency, the detections when no output file was asked for, what was written.

    ``explained``: a problem's own line follows and says why nothing may have been processed.
    """
    if quiet:
        return
    if stats.frames:
        print(stats.speed_line(detector.backend, detector.variant, elapsed), file=stream)
        if not outputs.files:
            print(stats.detection_line(), file=stream)
    elif not explained:
        print("bbme: no frame processed", file=stream)
    written = outputs.describe()
    if written:
        print("bbme: wrote " + ", ".join(written), file=stream)
    stream.flush()


def detector_or_error(args: argparse.Namespace, *, maps: bool, fps: float | None = None) -> Detector | int:
    """The detector, or the exit status after printing why it cannot be made."""
    try:
        return make_detector(args, maps=maps, fps=fps)
    except (TypeError, ValueError) as exc:
        option_error(exc)
        return 2
    except BackendUnavailableError as exc:
        error(str(exc))
        return 1


def steering_options_valid(args: argparse.Namespace) -> bool:
    """Check --path-width and --margin before any work, printing why when they are bad."""
    try:
        steer([], 1, path_width=args.path_width, margin=args.margin)
    except (TypeError, ValueError) as exc:
        option_error(exc)
        return False
    return True


def run(args: argparse.Namespace) -> int:
    quiet_opencv()
    if args.max_frames is not None and args.max_frames < 2:
        error(f"--max-frames must be >= 2 (detection compares consecutive frames), got {args.max_frames}")
        return 2
    if not fps_option_valid(args):
        return 2
    try:
        check_output_paths(args)
    except OutputError as exc:
        error(str(exc))
        return 1
    if not steering_options_valid(args):
        return 2
    serve_at = serve_address_or_error(args)
    if isinstance(serve_at, int):
        return serve_at
    if getattr(args, "decode", "cpu") == "nvdec":
        source = open_nvdec_or_error(args, error)
        if isinstance(source, int):
            return source
    else:
        try:
            source = open_source(args.input, topic=args.topic)
        except InputError as exc:
            error(str(exc))
            return 1
    detector = detector_or_error(args, maps=bool(args.panels) or serve_at is not None,
                                 fps=args.fps if args.fps else source.fps)
    if isinstance(detector, int):
        source.close()
        return detector
    with live_view_or_none(serve_at, detector, args) as live:
        if live is False:
            source.close()
            return 1
        return run_pipeline(source, detector, args, input_name=str(args.input), live=live)
