"""The report as text: markdown tables of the rows, the summary per preset, the steps and the targets."""

from __future__ import annotations

from typing import Sequence

from .engines import DEVICE_STEPS, STEPS
from .report import REFERENCE_FAMILY, Report
from .specs import paper_config

__all__ = ["results_table", "summary_table", "searches_table", "steps_table", "targets_table", "format_report",
           "BASELINES"]

#: Comparison columns: family -> heading.
BASELINES = {"opencv-stereobm": "x StereoBM", "opencv-sad": "x same SAD", "opencv-dis": "x DIS",
             REFERENCE_FAMILY: "x reference"}


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]], right: set[int]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(header)]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) if i in right else c.ljust(w)
                                 for i, (c, w) in enumerate(zip(cells, widths))) + " |"

    rule = "|" + "|".join(("-" * (w + 1) + ":") if i in right else ("-" * (w + 2))
                          for i, w in enumerate(widths)) + "|"
    return "\n".join([line(header), rule] + [line(r) for r in rows])


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}x"


def _mib(n: int) -> str:
    return f"{n / 2**20:.1f}"


def _fps(m) -> str:
    if len(m.fps_runs) > 1:
        low, high = m.spread
        return f"{m.fps:.1f} [{low:.0f}-{high:.0f}]"
    return f"{m.fps:.1f}"


def _ms(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def results_table(report: Report) -> str:
    """Every row, markdown: fps (with the runs' spread), latency p50/p99 a call, device time, ratios."""
    header = ["backend", "variant", "config", "mode", "preset", "maps", "busy", "frames", "fps", "p50 ms",
              "p99 ms", "device ms"] + list(BASELINES.values()) + ["target", "met", "MiB/stream dev", "host",
                                                                    "constant"]
    rows = []
    for m in report.measurements:
        per_stream = {k: v // m.batch for k, v in m.memory_end.items()}
        rows.append([m.backend, m.variant, m.config, m.mode, m.preset or "-", "-" if m.maps is None else str(m.maps),
                     str(m.load), m.frames, _fps(m), _ms(m.p50_ms), _ms(m.p99_ms), _ms(m.device_ms)]
                    + [_ratio(m.ratios.get(f)) for f in BASELINES]
                    + [f"{m.target_fps:.0f}", "yes" if m.target_met else "NO", _mib(per_stream.get("device", 0)),
                       _mib(per_stream.get("host", 0)), "yes" if m.memory_constant else "NO"])
    return markdown_table(header, rows, right=set(range(8, 8 + 4 + len(BASELINES) + 1)) | {18, 19})


def summary_table(report: Report, preset: str) -> str:
    """One row per engine: the whole detector with ``preset`` (maps=True, host frames, nothing else busy) per
    configuration, fps with latency p50/p99, and the ratios to each baseline at the paper setting."""
    configs = [c for c in report.configs
               if any(m.config == c and m.mode == "detector" and m.preset == preset for m in report.measurements)]
    engines = list(dict.fromkeys((m.backend, m.variant) for m in report.measurements))
    paper = paper_config()
    header = ["backend", "variant"] + [f"{c} fps (p50/p99 ms)" for c in configs] + \
             [f"{heading} ({paper})" for heading in BASELINES.values()]
    rows = []
    for backend, variant in engines:
        found = {m.config: m for m in report.measurements if (m.backend, m.variant) == (backend, variant)
                 and m.mode == "detector" and m.preset == preset and m.maps and m.load == 0}
        if not found:
            continue
        cells = [backend, variant]
        for config in configs:
            m = found.get(config)
            cells.append("-" if m is None else f"{_fps(m)} ({m.p50_ms:.2f}/{m.p99_ms:.2f})")
        at_paper = found.get(paper)
        cells += [_ratio(at_paper.ratios.get(f)) if at_paper else "-" for f in BASELINES]
        rows.append(cells)
    return markdown_table(header, rows, right=set(range(2, len(header))))


def searches_table(report: Report) -> str:
    """What each engine's search computes, at each configuration."""
    seen = {}
    for m in report.measurements:
        seen.setdefault((m.backend, m.variant, m.config), m.search)
    rows = [[b, v, c, s] for (b, v, c), s in seen.items()]
    return markdown_table(["backend", "variant", "config", "search"], rows, right=set())


def steps_table(report: Report) -> str:
    """Milliseconds per step, one stream: host clock (device synchronized after each), and the device's own."""
    header = ["backend", "variant", "config"] + list(STEPS) + [f"{s} (device)" for s in DEVICE_STEPS] + ["costliest"]
    rows = [[s.backend, s.variant, s.config] + [f"{s.median_ms[k]:.3f}" for k in STEPS]
            + [_ms((s.device_ms or {}).get(k)) for k in DEVICE_STEPS] + [s.costliest] for s in report.steps]
    return markdown_table(header, rows, right=set(range(3, 3 + len(STEPS) + len(DEVICE_STEPS))))


def targets_table(report: Report) -> str:
    rows = []
    for t in report.targets():
        met = {True: "yes", False: "NO", None: "(reported)"}[t["met"]]
        bound = f"{t['fraction_of_bound']:.1%} of {t['bound_fps']} ({t['bound']})" if "bound_fps" in t else "-"
        latency = f"{t['p50_ms']:.3f}/{t['p99_ms']:.3f}" if "p50_ms" in t else "-"
        rows.append([t["target"], "-" if t["required"] is None else str(t["required"]), str(t["measured"]), met,
                     t["by"] or "-", latency, bound])
    return markdown_table(["target", "required", "measured", "met", "by", "p50/p99 ms", "of the GPU bound"], rows,
                          right={1, 2, 5})


def copy_lines(report: Report) -> list[str]:
    lines = []
    for name, figures in report.copy_bandwidth.items():
        if "error" in figures:
            lines.append(f"{name}: not measured ({figures['error']})")
            continue
        parts = [f"{key.replace('_h2d_bytes_s', '')} {value / 1e9:.1f} GB/s" for key, value in figures.items()
                 if key.endswith("_bytes_s")]
        lines.append(f"{name}: host to device, {figures['bytes'] / 1e6:.1f} MB copies: " + ", ".join(parts))
    return lines


def _thread_settings(machine: dict) -> str:
    settings = machine.get("thread_settings") or {}
    return ", ".join(f"{name}={value}" for name, value in settings.items()) or "none"


def format_report(report: Report, *, markdown: bool = False) -> str:
    """The tables as text: the summary per preset, every row, the searches, the steps, the targets, then
    notes and errors. With ``markdown``, headed by the command, machine and versions (for ``bench/results/``)."""
    parts = []
    if markdown:
        mach, ver = report.machine, report.versions
        parts += [
            f"# bbme bench, {report.started}", "",
            f"Command: `{' '.join(report.command)}`", "",
            f"Machine: {mach['cpu']}, {mach['usable_cores']} usable cores of {mach['logical_cores']}, "
            f"{mach['platform']}" + (f"; GPUs: {'; '.join(mach['gpus'])}" if mach["gpus"] else "; no GPU")
            + (f"; OpenCL CPU devices: {'; '.join(mach['opencl_cpus'])}" if mach.get("opencl_cpus") else ""),
            "", "Versions: " + ", ".join(f"{k} {v}" for k, v in ver.items()), "",
            f"OpenCV threads: {mach.get('opencv_threads', '-')} (OpenCV's default). Thread settings in the "
            f"environment: {_thread_settings(mach)}. Load average (1, 5, 15 min) "
            f"at the start {mach.get('load_average_start')}, at each round's start "
            f"{mach.get('load_average_rounds')}, at the end {mach.get('load_average_end')}.", "",
        ]
    repeats = report.settings.get("repeats", 1)
    parts.append("Configurations: " + "; ".join(f"{name} = {c['label']}" for name, c in report.configs.items()))
    parts.append(f"Each figure: the median over the timed calls, {report.settings['seconds_per_measurement']} s "
                 f"budget per measurement" + (f"; then the median of {repeats} interleaved rounds, the rounds' "
                                              f"range in brackets" if repeats > 1 else "")
                 + "; fps counts frames of all streams; p50/p99: latency, frame in to obstacles out (of a call; "
                   "of two in a detector pipelined row, whose results come one call later).")
    presets = list(dict.fromkeys(m.preset for m in report.measurements if m.preset))
    for preset in presets:
        parts += ["", f"Summary, whole detector, {preset} preset (maps=True, host frames):", "",
                  summary_table(report, preset)]
    parts += ["", "Every row:", "", results_table(report)]
    if report.measurements:
        parts += ["", "What each engine's search computes:", "", searches_table(report)]
    if report.steps:
        parts += ["", "Milliseconds per step (one stream, device synchronized after each step; device: on the "
                      "device's own clock, from a mark before the step to one after it):", "", steps_table(report)]
    if report.targets():
        parts += ["", "Targets:", "", targets_table(report)]
    for title, lines in (("Copy bandwidth", copy_lines(report)), ("Notes", report.notes),
                         ("Unavailable here", [f"{k}: {v}" for k, v in report.unavailable.items()]),
                         ("Errors", report.errors)):
        if lines:
            parts += ["", f"{title}:"] + [f"- {line}" for line in lines]
    parts += ["", f"Measured in {report.elapsed_s:.0f} s."]
    return "\n".join(parts)
