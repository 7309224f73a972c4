"""The tables of a ``bbme bench --json`` record again, as ``--markdown`` wrote them.

::

    python bench/render_json.py bench/results/2026-12-21-h100-opencl.json > table.md

For a run whose markdown did not come back with its JSON (a GPU pass that
returned only some of its files), or to read an old record with today's tables.
"""

from __future__ import annotations

import argparse
import json

from bbme.benchmark import Report, format_report


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("record", help="a bbme bench --json file")
    args = parser.parse_args(argv)
    with open(args.record) as f:
        print(format_report(Report.from_dict(json.load(f)), markdown=True))


if __name__ == "__main__":
    main()
