"""``bbme backends`` (alias ``bbme devices``): what can run here, and why the rest cannot."""

from __future__ import annotations

import argparse
import json
import warnings

from ..backends import backends, get_backend, resolve, unavailable, variants


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of text")


def describe() -> dict:
    """Every usable backend with its kind, description and variants; the unusable ones with the
    reason; and what ``backend='auto'`` picks (with the reason when that is a CPU)."""
    available = []
    for name in backends():
        backend = get_backend(name)
        available.append({
            "name": name, "kind": backend.kind, "exact": bool(backend.exact),
            "description": backend.description, "variants": variants(name),
        })
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chosen, note = resolve("auto")
    return {
        "available": available,
        "unavailable": unavailable(),
        "auto": {"name": chosen.name, "kind": chosen.kind, "note": note},
    }


def run(args: argparse.Namespace) -> int:
    info = describe()
    if args.json:
        print(json.dumps(info, indent=2))
        return 0
    width = max([len(b["name"]) for b in info["available"]] + [len(n) for n in info["unavailable"]] + [8])
    print("Available here:")
    for b in info["available"]:
        exact = "" if b["exact"] else "  [not bit-exact: comparison only]"
        print(f"  {b['name']:<{width}}  {b['kind']:<3}  {b['description']}{exact}")
        print(f"  {'':<{width}}       variants: {', '.join(b['variants'])}")
    if info["unavailable"]:
        print("Not available:")
        for name, reason in info["unavailable"].items():
            print(f"  {name:<{width}}  {reason}")
    auto = info["auto"]
    print(f"backend='auto' uses: {auto['name']} ({auto['kind']})")
    if auto["note"]:
        note = auto["note"]
        print(f"  {note[len('bbme: '):] if note.startswith('bbme: ') else note}")
    return 0
