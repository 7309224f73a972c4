"""``bbme detect INPUT``: run the detector on a video, an image folder or pattern, or a camera.

Outputs, each optional: ``--out`` the input with obstacle boxes and the
steering decision drawn on it, ``--panels`` the paper's Fig. 3 view of each
frame, ``--json`` one JSON object per frame. Every input frame after the
first (which has nothing to be compared with) appears in every output, in
order.

Each JSON line holds ``frame`` (the input frame's index, from 1),
``threshold``, ``obstacles`` (boxes ``x0, y0, x1, y1`` in input pixels,
exclusive ends, and their ``blocks``), the steering ``decision``, ``free``
intervals, ``target`` and ``offset`` (see ``docs/STEERING.md``), and
``time_s``: the wall time of ``Detector.process`` for that frame. The
detector is warmed up on the first frame beforehand, so kernel compilation
is in no frame's time.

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
from dataclasses import dataclass, field
from pathlib import Path

from .. import render
from ..backends import BackendUnavailableError
from ..backends.fallback import DeviceFaultError
from ..detector import Detector
from ..outputs import check_outputs
from ..steering import steer
from ..video import (FrameSource, InputError, JsonLinesWriter, OutputError, check_output_path, open_source,
                     open_writer, quiet_opencv)

#: Frame rate of the written videos when the input declares none (image sequences, some cameras).
DEFAULT_FPS = 25.0


# -- arguments --------------------------------------------------------------


def add_detector_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of :class:`bbme.Detector` and of :func:`bbme.steer`."""
    group = parser.add_argument_group("detector")
    group.add_argument("--backend", default="auto",
                       help="backend name (see 'bbme backends'), or 'auto' for the fastest here (default)")
    group.add_argument("--variant", default=None, help="kernel variant (default: the backend's fastest)")
    group.add_argument("--fallback", choices=["cpu"], default=None,
                       help="if the device fails mid-stream, continue on a CPU backend from the previous "
                            "frame (one warning line) instead of stopping")
    group.add_argument("--block-size", type=int, default=8, metavar="S", help="block side in processed pixels (8)")
    group.add_argument("--search-range", type=int, default=16, metavar="R",
                       help="horizontal search range -R..R in processed pixels (16)")
    group.add_argument("--scale", type=int, default=2, help="integer downscale factor before matching (2)")
    group.add_argument("--min-column-blocks", type=int, default=3, metavar="N",
                       help="masked blocks a block column needs to count as obstacle (3)")
    group = parser.add_argument_group("steering (see docs/STEERING.md)")
    group.add_argument("--path-width", type=float, default=0.3, metavar="F",
                       help="fraction of the image width the robot needs to pass (0.3)")
    group.add_argument("--margin", type=float, default=0.0, metavar="F",
                       help="clearance added to each side of every obstacle, fraction of the width (0)")


def add_output_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("outputs")
    group.add_argument("--out", metavar="FILE.mp4",
                       help="annotated video: boxes, free space and steering decision (or a folder for PNGs)")
    group.add_argument("--panels", metavar="FILE.mp4|DIR",
                       help="the paper's Fig. 3 view per frame, as a video or a folder of PNGs "
                            "(frame_NNNNNN.png; earlier ones there are replaced)")
    group.add_argument("--json", metavar="FILE.jsonl", help="one JSON object per frame")
    group.add_argument("--fps", type=float, default=None,
                       help=f"frame rate of written videos (default: the input's, else {DEFAULT_FPS:g})")
    group.add_argument("--no-progress", action="store_true", help="never show the progress bar")


EPILOG = ("Exit status: 0 done; 1 the input or an output failed (what was processed is still written); "
          "2 bad arguments; 130 interrupted by Ctrl-C (outputs finalised).")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.add_argument("input",
                        help="a video file, a folder of images, a printf pattern of numbered images "
                             "(frames/%%05d.jpg) or a camera index (0)")
    parser.add_argument("--max-frames", type=int, default=None, metavar="N",
                        help="read at most N input frames (a camera runs until Ctrl-C otherwise)")
    add_detector_arguments(parser)
    add_output_arguments(parser)


# -- the pipeline -----------------------------------------------------------


def error(message: str) -> None:
    """Print one ``bbme: ...`` line on stderr."""
    print(f"bbme: {message}", file=sys.stderr, flush=True)


_OPTION_NAMES = ("block_size", "search_range", "scale", "min_column_blocks", "path_width", "margin",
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


def make_detector(args: argparse.Namespace, *, maps: bool) -> Detector:
    """The detector the options ask for; a fallback warning is printed as one line."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        detector = Detector(block_size=args.block_size, search_range=args.search_range, scale=args.scale,
                            min_column_blocks=args.min_column_blocks, backend=args.backend,
                            variant=args.variant, maps=maps, fallback=getattr(args, "fallback", None))
    for warning in caught:
        warning_line(warning.message)
    return detector


@dataclass
class Stats:
    """Per-frame detector times, in seconds."""

    times: list[float] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return len(self.times)

    def mean_fps(self) -> float:
        total = sum(self.times)
        return self.frames / total if total > 0 else math.inf

    def worst_fps(self) -> float:
        worst = max(self.times, default=0.0)
        return 1.0 / worst if worst > 0 else math.inf


class Progress:
    """A one-line progress bar on stderr, drawn only on a terminal and only once a run lasts.

    Its rate is frames per second of the whole loop (decoding, detection,
    drawing, writing), since the start.
    """

    DELAY_S = 0.5
    INTERVAL_S = 0.1

    def __init__(self, total: int | None, *, enabled: bool, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.total = total
        self.enabled = enabled and getattr(self.stream, "isatty", lambda: False)()
        self.start = time.perf_counter()
        self._last = 0.0
        self._done = 0
        self._drawn = False

    def update(self, done: int) -> None:
        self._done = done
        if not self.enabled:
            return
        now = time.perf_counter()
        if now - self.start < self.DELAY_S or now - self._last < self.INTERVAL_S:
            return
        self._last = now
        self._draw(now)

    def _draw(self, now: float) -> None:
        elapsed = now - self.start
        fps = self._done / elapsed if elapsed > 0 else 0.0
        if self.total:
            fraction = min(1.0, self._done / self.total)
            filled = int(30 * fraction)
            text = f"\r[{'#' * filled}{'.' * (30 - filled)}] {self._done}/{self.total} frames  {fps:6.1f} fps"
        else:
            text = f"\r{self._done} frames  {fps:6.1f} fps"
        self.stream.write(text)
        self.stream.flush()
        self._drawn = True

    def finish(self) -> None:
        """Draw the final count (if the bar is showing) and end its line."""
        if self._drawn:
            self._draw(time.perf_counter())
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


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
        self.json = JsonLinesWriter(json_path) if json_path else None

    def write(self, frame, result, steering, seconds: float) -> None:
        index = result.frame_index
        if self.annotated is not None:
            self.annotated.write(render.annotate(frame, result, steering), index)
        if self.panels is not None:
            image = render.panels(frame, result, self.params, steering, tile_width=self.tile_width)
            self.panels.write(image, index)
        if self.json is not None:
            record = {
                "frame": index,
                "threshold": result.threshold,
                "obstacles": [o.as_dict() for o in result.obstacles],
                **steering.as_dict(),
                "time_s": round(seconds, 6),
            }
            self.json.write(record)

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


def check_output_paths(args: argparse.Namespace) -> None:
    """Fail before any work if an output cannot be written, is an input, or shares a path with another."""
    for path in (args.out, args.panels):
        if path:
            check_output_path(path)
    if args.json:
        json_path = Path(args.json)
        parent = json_path.parent if str(json_path.parent) else Path(".")
        if not parent.is_dir():
            raise OutputError(f"cannot write {json_path}: folder {parent} does not exist")
        if json_path.is_dir():
            raise OutputError(f"cannot write {json_path}: it is a folder")
    check_outputs([args.input], {"--out": args.out, "--panels": args.panels, "--json": args.json})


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
                 input_name: str) -> int:
    """Detect on every frame of ``source`` and write the outputs ``args`` asks for.

    Returns the exit status (see the module's docstring) after printing the
    summary on stdout and, on failure, one line on stderr.
    """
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
    progress = Progress(None if total is None else max(total - 1, 0), enabled=not args.no_progress)
    stats = Stats()
    status, problem = 0, None
    started = time.perf_counter()
    try:
        with stop_on_interrupt() as interrupt, warnings_as_lines():
            for count, frame in enumerate(source, start=1):
                try:
                    if count == 1:
                        warm_up(detector, frame)
                    tick = time.perf_counter()
                    result = detector.process(frame)
                except ValueError as exc:  # e.g. a frame too small for one block
                    raise InputError(f"{input_name}: {exc}") from None
                seconds = time.perf_counter() - tick
                if result is not None:
                    steering = steer(result, path_width=args.path_width, margin=args.margin)
                    outputs.write(frame, result, steering, seconds)
                    stats.times.append(seconds)
                    progress.update(stats.frames)
                if interrupt["stop"]:
                    raise KeyboardInterrupt
                if args.max_frames is not None and count >= args.max_frames:
                    break
        if source.frames_read < 2:
            status, problem = 1, (f"{input_name} delivered {source.frames_read} frame(s); detection compares "
                                  f"consecutive frames and needs at least 2")
    except (InputError, OutputError, DeviceFaultError) as exc:
        status, problem = 1, str(exc)
    except KeyboardInterrupt:
        status, problem = 130, f"interrupted after {stats.frames} frames"
    finally:
        with sigint_deferred() as held:
            progress.finish()
            try:
                outputs.close()
            except OutputError as exc:  # the run's own problem, if any, is told first
                status, problem = 1, "; ".join(filter(None, (problem, str(exc))))
            source.close()
        if held and status != 130:
            status, problem = 130, f"interrupted after {stats.frames} frames"
    elapsed = time.perf_counter() - started
    if stats.frames:
        print(f"bbme: {stats.frames} frames on {detector.backend} ({detector.variant}): "
              f"mean {stats.mean_fps():.1f} fps, worst {stats.worst_fps():.1f} fps "
              f"(detector time); {elapsed:.1f} s in all")
    elif not problem:  # a problem's own line says why nothing was processed
        print("bbme: no frame processed")
    written = outputs.describe()
    if written:
        print("bbme: wrote " + ", ".join(written))
    sys.stdout.flush()
    if problem:
        error(problem + ("; what was processed is written" if written and stats.frames else ""))
    return status


def detector_or_error(args: argparse.Namespace, *, maps: bool) -> Detector | int:
    """The detector, or the exit status after printing why it cannot be made."""
    try:
        return make_detector(args, maps=maps)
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
    try:
        source = open_source(args.input)
    except InputError as exc:
        error(str(exc))
        return 1
    detector = detector_or_error(args, maps=bool(args.panels))
    if isinstance(detector, int):
        source.close()
        return detector
    return run_pipeline(source, detector, args, input_name=str(args.input))
