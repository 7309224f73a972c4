"""The short GPU table of a ``bbme bench --json`` run: host frames, frames on the device and batches side by side.

::

    python bench/gpu_summary.py gpu-out/bench-gpu.json

Per GPU engine: the whole detector (paper preset) from host frames and the
pipeline with frames preloaded on the device, one stream, at the paper
setting and at 1080p; 64 (or the run's batch of) streams per call, host and
device frames; and the default preset from host frames, frame by frame and pipelined
(``submit``/``collect``; its latency is of two calls). Each cell is fps with
the rounds' range and the latency p50/p99 in ms. Then the measured copy
bandwidth with the bounds it implies, and the GPU targets.
"""

from __future__ import annotations

import argparse
import json

from bbme.benchmark.tables import markdown_table

#: (heading, config, mode prefix, preset): the columns, in order.
COLUMNS = (
    ("paper, 1 stream, host frames", "paper", "detector", "paper"),
    ("paper, 1 stream, device frames", "paper", "resident", None),
    ("paper, batched, host frames", "paper", "batch", None),
    ("paper, batched, device frames", "paper", "resident batch", None),
    ("1080p, 1 stream, host frames", "1080p", "detector", "paper"),
    ("1080p, 1 stream, device frames", "1080p", "resident", None),
    ("paper, default preset, host frames", "paper", "detector", "default"),
    ("paper, default preset, pipelined", "paper", "detector pipelined", "default"),
)


def _cell(rows: list[dict], config: str, mode: str, preset: str | None) -> str:
    for m in rows:
        base = m["mode"].rstrip("0123456789 ").strip()
        if m["config"] == config and base == mode and m.get("preset") == preset and m.get("load", 0) == 0 \
                and m.get("maps") in (None, True):
            runs = m.get("fps_runs") or [m["fps"]]
            spread = f" [{min(runs):.0f}-{max(runs):.0f}]" if len(runs) > 1 else ""
            batch = f" x{m['batch']}" if m["batch"] > 1 else ""
            return f"{m['fps']:.0f}{spread}{batch} ({m['p50_ms']:.3f}/{m['p99_ms']:.3f})"
    return "-"


def summary(data: dict) -> str:
    gpu_rows = [m for m in data["measurements"] if m["kind"] == "gpu"]
    engines = list(dict.fromkeys((m["backend"], m["variant"]) for m in gpu_rows))
    table = [[f"{b}/{v}"] + [_cell([m for m in gpu_rows if (m["backend"], m["variant"]) == (b, v)], *column[1:])
                             for column in COLUMNS] for b, v in engines]
    parts = [f"GPUs: {'; '.join(data['machine'].get('gpus') or ['none'])}",
             "fps [range of the rounds] (latency p50/p99 ms a call)", "",
             markdown_table(["engine"] + [c[0] for c in COLUMNS], table, right=set(range(1, len(COLUMNS) + 1)))]
    for name, figures in data.get("copy_bandwidth", {}).items():
        rates = {k: v for k, v in figures.items() if k.endswith("_bytes_s")}
        line = ", ".join(f"{k.replace('_h2d_bytes_s', '')} {v / 1e9:.1f} GB/s" for k, v in rates.items())
        if "pinned_h2d_bytes_s" in rates:
            pinned = rates["pinned_h2d_bytes_s"]
            line += (f"; copy bound of host BGR frames: paper {pinned / (640 * 480 * 3):,.0f} fps, "
                     f"1080p {pinned / (1920 * 1080 * 3):,.0f} fps")
        parts.append(f"{name}: host to device {line or figures.get('error', '-')}")
    targets = [t for t in data.get("targets", []) if t["target"].startswith("GPU")]
    if targets:
        parts += ["", markdown_table(
            ["target", "required", "measured", "met", "by", "of the bound"],
            [[t["target"], str(t["required"]), str(t["measured"]), str(t["met"]), t["by"],
              f"{t['fraction_of_bound']:.1%} of {t['bound_fps']}" if "bound_fps" in t else "-"] for t in targets],
            right={1, 2})]
    return "\n".join(parts)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("json", help="the run's JSON (bbme bench --json)")
    args = parser.parse_args(argv)
    with open(args.json) as f:
        print(summary(json.load(f)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
