"""``--serve``: the live view of ``bbme detect`` (see :mod:`bbme.liveview`)."""

from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager

from ..liveview import DEFAULT_ADDRESS, parse_address, start_live_view

__all__ = ["add_live_view_arguments", "serve_address_or_error", "live_view_or_none"]


def add_live_view_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("live view")
    group.add_argument("--serve", nargs="?", const=DEFAULT_ADDRESS, default=None, metavar="HOST:PORT",
                       help=f"show the annotated video, the Fig. 3 panels and the decision in a browser at "
                            f"http://HOST:PORT/ (default {DEFAULT_ADDRESS}; port 0 picks a free one); "
                            f"only on the loopback unless --serve-any")
    group.add_argument("--serve-any", action="store_true",
                       help="allow --serve on an address other than the loopback: anyone who can reach it "
                            "sees the camera")


def serve_address_or_error(args: argparse.Namespace) -> str | None | int:
    """The checked ``--serve`` address, ``None`` without one, or exit status 2 after saying why."""
    address = getattr(args, "serve", None)
    if address is None:
        return None
    try:
        parse_address(address, allow_any=args.serve_any)
    except ValueError as exc:
        print(f"bbme: --serve: {exc}", file=sys.stderr, flush=True)
        return 2
    return address


@contextmanager
def live_view_or_none(address: str | None, detector, args: argparse.Namespace):
    """The running live view while inside (``None`` without ``--serve``; ``False`` if it cannot start)."""
    if address is None:
        yield None
        return
    try:
        live = start_live_view(address, params=detector.params, allow_any=args.serve_any)
    except OSError as exc:
        print(f"bbme: cannot serve the live view at {address}: {exc.strerror or exc}", file=sys.stderr, flush=True)
        yield False
        return
    # The address is what the user needs to use the view at all, so it is printed even with --quiet.
    print(f"bbme: live view at {live.url}", file=sys.stderr, flush=True)
    try:
        yield live
    finally:
        live.close()
