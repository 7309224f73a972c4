"""``bbme batch INPUT... --out-dir DIR``: every recording of a fleet through the detector (:func:`bbme.fleet.run_batch`).

INPUTs are video files, image folders, bags, MOTChallenge folders, or text
files listing them (one per line, ``#`` comments). Each recording is one
unit of work, on worker processes over every GPU (else every usable core)
here, or with ``--engine ray`` on the actors of a Ray cluster. Per
recording: ``recordings/ID.jsonl`` and its summary row; for the run:
``frames.csv`` (or ``--table parquet``), ``summary.csv`` and
``summary.json``, with the ``bbme evaluate`` metrics where ground truth sits
beside a recording. A rerun skips the recordings complete in DIR and says
which. See docs/FLEET.md.

Exit status: 0 every recording done; 1 some failed (each listed with its
reason) or an output failed; 2 bad arguments; 130 interrupted by Ctrl-C
(what is complete stays; a rerun does the rest).
"""

from __future__ import annotations

import argparse
import sys

from ..backends import BackendUnavailableError
from ..fleet import ENGINES, BatchError, run_batch
from ..fleet.ray_engine import RayUnavailableError
from ..fleet.report import evaluation_table, failure_lines, recording_table, worker_table
from ..fleet.tables import TABLE_FORMATS
from ..outputs import OutputError
from ..sources import quiet_opencv
from .detect import add_detector_arguments, error, option_error, warnings_as_lines

EPILOG = ("Exit status: 0 every recording done; 1 some failed (listed) or an output failed; 2 bad arguments; "
          "130 interrupted (a rerun does the rest). Engines, devices and figures: docs/FLEET.md.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help="a video file, image folder, bag, MOTChallenge folder, or a .txt/.list file listing them")
    parser.add_argument("--out-dir", required=True, metavar="DIR",
                        help="the batch folder (created if absent; a rerun skips what is complete there)")
    parser.add_argument("--topic", default=None, help="image topic of the bags (default: each bag's only one)")
    group = parser.add_argument_group("engine")
    group.add_argument("--engine", choices=ENGINES, default="local",
                       help="'local': worker processes here (default); 'ray': actors of a Ray cluster "
                            "(pip install 'bbme[ray]')")
    group.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                       help="the Ray cluster to join (default: start a local one for this run)")
    group.add_argument("--num-cpus", type=int, default=None, metavar="N",
                       help="CPUs of the local Ray cluster started when --address is not given (default: all)")
    group.add_argument("--devices", default=None, metavar="LIST",
                       help="local engine: comma-separated backend names to put workers on "
                            "(warp:cuda:0,warp:cuda:1); default: every visible GPU, else the CPU")
    group.add_argument("--workers", type=int, default=None, metavar="N",
                       help="worker count, spread over the devices (default: one per GPU, else one per usable core)")
    group.add_argument("--split-every", type=int, default=None, metavar="N",
                       help="cut recordings into pieces of N frames for several workers, one frame of overlap "
                            "(tracks restart at each cut)")
    group.add_argument("--retries", type=int, default=2, metavar="N",
                       help="further attempts of a recording whose worker died or whose device failed (2)")
    parser.add_argument("--table", choices=sorted(TABLE_FORMATS), default="csv",
                        help="format of the per-frame table: csv (default) or parquet (needs pyarrow)")
    add_detector_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="never show the progress bar")
    parser.add_argument("-q", "--quiet", action="store_true",
                        help="no progress bar and no end tables (messages and failures are still printed)")


def _report(report, *, quiet: bool) -> None:
    out = sys.stdout
    if not quiet:
        if report.rows:
            print(recording_table(report), file=out)
        if report.workers:
            print("\n" + worker_table(report), file=out)
        if report.evaluation is not None:
            print("\n" + evaluation_table(report), file=out)
        counts = (f"{len(report.processed)} processed, {len(report.skipped)} skipped (complete before), "
                  f"{len(report.failed)} failed")
        print(f"\nbbme: {counts} in {report.elapsed_s:.1f} s; wrote {', '.join(str(p) for p in report.files)}",
              file=out)
        out.flush()
    for line in failure_lines(report):
        error(line)


def run(args: argparse.Namespace) -> int:
    quiet_opencv()
    devices = None if args.devices is None else [d.strip() for d in args.devices.split(",") if d.strip()]
    progress = not (args.no_progress or args.quiet) and sys.stderr.isatty()
    try:
        with warnings_as_lines():
            report = run_batch(
                args.inputs, args.out_dir, engine=args.engine, backend=args.backend, devices=devices,
                workers=args.workers, address=args.address, num_cpus=args.num_cpus, split_every=args.split_every,
                retries=args.retries, table=args.table, topic=args.topic, preset=args.preset,
                block_size=args.block_size, search_range=args.search_range, scale=args.scale,
                min_column_blocks=args.min_column_blocks, variant=args.variant, fallback=args.fallback,
                path_width=args.path_width, margin=args.margin, progress=progress, log=error)
    except BatchError as exc:
        error(str(exc))
        return 2
    except (TypeError, ValueError) as exc:
        option_error(exc)
        return 2
    except (OutputError, BackendUnavailableError, RayUnavailableError) as exc:
        error(str(exc))
        return 1
    except KeyboardInterrupt:
        error("interrupted")
        return 130
    _report(report, quiet=args.quiet)
    if report.interrupted:
        error(f"interrupted; {len(report.processed)} recording(s) complete, a rerun does the rest")
        return 130
    return 1 if report.failed else 0
