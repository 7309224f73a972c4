"""``bbme bench``: benchmark every backend and kernel variant, print the tables, write JSON and markdown."""

from __future__ import annotations

import argparse
import sys

from .. import benchmark
from ..backends import BackendUnavailableError


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    configs = ", ".join(f"{c.name} ({c.label})" for c in benchmark.CONFIGS.values())
    parser.add_argument("--configs", metavar="NAMES",
                        help=f"comma-separated configurations of bench/specs/configs.json (default "
                             f"{','.join(benchmark.specs.default_configs())}; --quick: "
                             f"{','.join(benchmark.QUICK_CONFIGS)}): {configs}")
    parser.add_argument("--backends", metavar="NAMES",
                        help="comma-separated backend names (default every backend usable here, see `bbme backends`)")
    parser.add_argument("--variants", metavar="NAMES",
                        help="comma-separated kernel variants to measure (default all of each backend)")
    parser.add_argument("--quick", action="store_true",
                        help="short pass for CI: the quick configurations, 0.4 s a measurement, no maps=False "
                             "detector rows, no busy cores")
    parser.add_argument("--repeat", metavar="N", type=_positive_int, default=1,
                        help="take every measurement N times in interleaved rounds; each figure is then the "
                             "median of the rounds, with their range (default 1)")
    parser.add_argument("--data", metavar="DIR",
                        help="the data folder of the real clips (default $BBME_DATA); configurations with a clip "
                             "are skipped, with a note, without it")
    parser.add_argument("--json", metavar="PATH", help="write every figure, the machine and the versions here")
    parser.add_argument("--markdown", metavar="PATH",
                        help="write the tables with the command, machine and versions as markdown here")
    parser.add_argument("--fail-below", metavar="FPS", type=_positive_float,
                        help="exit 1 if any bit-exact kernel backend (not the reference, not a comparison engine) "
                             "is below FPS at the paper setting (pipeline and whole detector, host frames), "
                             "or if no kernel backend was measured there")
    parser.add_argument("--frames", metavar="N", type=_positive_int,
                        help="time exactly N calls per measurement instead of a time budget")
    parser.add_argument("--seconds", metavar="S", type=_positive_float,
                        help="time budget of each measurement (default 1.5; --quick 0.4)")
    parser.add_argument("--batch", metavar="N", type=_positive_int, default=None,
                        help=f"streams per call in the batched mode at the paper setting "
                             f"(default {benchmark.default_batch()}; 1: none)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _command_line(args: argparse.Namespace) -> list[str]:
    """The options as given, spelled as a ``bbme bench`` command line (for the report)."""
    line = ["bbme", "bench"]
    for option in ("configs", "backends", "variants", "data", "json", "markdown", "fail_below", "frames", "seconds",
                   "batch"):
        value = getattr(args, option)
        if value is not None:
            line += [f"--{option.replace('_', '-')}", f"{value:g}" if isinstance(value, float) else str(value)]
    if args.repeat != 1:
        line += ["--repeat", str(args.repeat)]
    line += [flag for flag in ("--quick", "--quiet") if getattr(args, flag[2:])]
    return line


def _paper_rows(report, args) -> int:
    """Exit status of ``--fail-below``: 1 for slow kernel rows, or for none measured at the paper setting."""
    kernels = [m for m in report.measurements if benchmark.is_kernel(m) and m.config == benchmark.PAPER]
    if not kernels:
        print(f"bbme bench: --fail-below: no bit-exact kernel backend was measured at {benchmark.PAPER}, "
              f"so nothing shows it reaches {args.fail_below:g} fps", file=sys.stderr)
        return 1
    slow = benchmark.fail_below(report, args.fail_below)
    for m in slow:
        preset = f", {m.preset} preset, maps={m.maps}" + (f", {m.load} core(s) busy" if m.load else "") \
            if m.preset else ""
        print(f"bbme bench: {m.backend}/{m.variant} runs {m.fps:.1f} fps at {benchmark.PAPER} ({m.mode}{preset}), "
              f"below --fail-below {args.fail_below:g}", file=sys.stderr)
    return 1 if slow else 0


def run(args: argparse.Namespace) -> int:
    if args.fail_below is not None and args.configs is not None:
        named = [c.strip() for c in args.configs.split(",")]
        if benchmark.PAPER not in named:
            print(f"bbme bench: --fail-below checks the {benchmark.PAPER!r} configuration; "
                  f"--configs must include it, got {args.configs!r}", file=sys.stderr)
            return 2

    def log(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    try:
        from ..evaluation.real import data_folder

        report = benchmark.run_benchmarks(
            configs=args.configs, backends=args.backends, variants=args.variants, quick=args.quick,
            seconds=args.seconds, frames=args.frames, batch=args.batch, repeats=args.repeat,
            data=data_folder(args.data), log=log, command=_command_line(args),
        )
    except (ValueError, TypeError, BackendUnavailableError) as exc:
        print(f"bbme bench: {exc}", file=sys.stderr)
        return 2
    print(benchmark.format_report(report))
    if args.json:
        report.write_json(args.json)
        print(f"\nwrote {args.json}")
    if args.markdown:
        with open(args.markdown, "w") as f:
            f.write(benchmark.format_report(report, markdown=True) + "\n")
        print(f"wrote {args.markdown}")
    status = 0
    if report.errors:
        print(f"bbme bench: {len(report.errors)} measurement(s) failed (see Errors)", file=sys.stderr)
        status = 1
    if args.fail_below is not None:
        status = max(status, _paper_rows(report, args))
    return status
