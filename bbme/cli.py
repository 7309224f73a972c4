"""The ``bbme`` command line.

Each subcommand lives in its own module exposing ``add_arguments(parser)``
and ``run(args) -> int``; ``COMMANDS`` is the table of them.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: subcommand -> (module, one-line help)
COMMANDS = {
    "demo": ("bbme.commands.demo", "run the detector on a generated clip and write the annotated video and panels"),
    "detect": ("bbme.commands.detect", "run the detector on a video, image folder, camera or bag"),
    "ros2": ("bbme.commands.ros2", "run the detector as a ROS 2 node (pip install 'bbme[ros2]')"),
    "backends": ("bbme.commands.backends", "list what can run here and why the rest cannot"),
    "bench": ("bbme.commands.bench", "benchmark every backend and kernel variant"),
    "batch": ("bbme.commands.batch", "run every recording of a fleet on every core and GPU here, or on a Ray cluster"),
    "evaluate": ("bbme.commands.evaluate", "score detector configurations against ground truth"),
    "scenes": ("bbme.commands.scenes", "write generated sequences with ground truth (MOTChallenge layout)"),
}
ALIASES = {"devices": "backends"}


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = argparse.ArgumentParser(prog="bbme", description="Moving-obstacle detection with one camera.")
    parser.add_argument("--version", action="version", version=f"bbme {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        aliases = [a for a, target in ALIASES.items() if target == name]
        p = sub.add_parser(name, help=help_text, description=help_text, aliases=aliases)
        mod = importlib.import_module(module)
        mod.add_arguments(p)
        p.set_defaults(_run=mod.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("bbme: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
