"""The acceptance targets of ``bench/specs/targets.json``, judged against a run's rows."""

from __future__ import annotations

from .bounds import gpu_bound
from .report import Measurement, Report, is_kernel
from .specs import paper_config, targets_spec

__all__ = ["row_target", "evaluate_targets", "fail_below", "base_mode"]


def base_mode(mode: str) -> str:
    """A mode without its batch size: ``batch 64`` -> ``batch``."""
    return mode.rstrip("0123456789 ").strip()


def _matches(m: Measurement, fields: dict) -> bool:
    for name, wanted in fields.items():
        value = base_mode(m.mode) if name == "mode" else getattr(m, name)
        if value != wanted:
            return False
    return True


def row_target(config: str, mode: str, kind: str) -> float:
    """The fps a row is held to: the first ``row_targets`` entry matching it, else ``default_fps``."""
    spec = targets_spec()
    for entry in spec["row_targets"]:
        if (entry["kind"], entry["config"], entry["mode"]) == (kind, config, base_mode(mode)):
            return float(entry["fps"])
    return float(spec["default_fps"])


def _metric(report: Report, target: dict, m: Measurement) -> float | None:
    metric = target.get("metric", "fps")
    if metric == "fps":
        return m.fps
    if metric.startswith("ratio:"):
        return m.ratios.get(metric.split(":", 1)[1])
    if metric == "vs":
        other = {"backend": m.backend, "variant": m.variant, "config": m.config, "mode": m.mode,
                 "preset": m.preset, "maps": m.maps, "load": m.load, **target["vs"]}
        found = [r for r in report.measurements if all(getattr(r, k) == v for k, v in other.items())]
        return m.fps / found[0].fps if found and found[0].fps > 0 else None
    raise ValueError(f"metric must be fps, ratio:FAMILY or vs, got {metric!r} (target {target['name']!r})")


def _bound(report: Report, m: Measurement) -> dict | None:
    config = report.config_objects.get(m.config)
    if config is None:
        return None
    measured = report.copy_bandwidth.get(m.backend, {})
    bound = gpu_bound(config, m.batch, copy_bytes_s=measured.get("pinned_h2d_bytes_s"))
    on_device = m.frames != "host"
    limit = bound["bound_fps"] if on_device else bound["host_bound_fps"]
    return {"bound_fps": round(limit), "fraction_of_bound": round(m.fps / limit, 4),
            "bound": "memory + launches" if on_device else
                     f"memory + launches + input copy at {bound['copy_bytes_s'] / 1e9:.1f} GB/s"
                     + (" (measured)" if "pinned_h2d_bytes_s" in measured else " (model)")}


def evaluate_targets(report: Report) -> list[dict]:
    """Each target with rows in this run: what it requires, what was measured, by which row, and whether met.

    A target without ``at_least`` is reported with ``met`` None. Rows whose
    memory changed over the stream are listed as failed targets too.
    """
    out = []
    for target in targets_spec()["targets"]:
        rows = [m for m in report.measurements if _matches(m, target["rows"])
                and (target.get("engines", "kernel") == "any" or is_kernel(m))
                and target.get("kind") in (None, m.kind)]
        valued = [(m, _metric(report, target, m)) for m in rows]
        valued = [(m, v) for m, v in valued if v is not None]
        if not valued:
            continue
        aggregate = target.get("aggregate", "max")
        if aggregate == "min":
            row, value = min(valued, key=lambda pair: pair[1])
        elif aggregate == "max":
            row, value = max(valued, key=lambda pair: pair[1])
        elif aggregate == "best":
            row, value = max(valued, key=lambda pair: pair[0].fps)
        else:
            raise ValueError(f"aggregate must be min, max or best, got {aggregate!r} (target {target['name']!r})")
        required = target.get("at_least")
        entry = {"target": target["name"], "required": required, "measured": round(value, 3 if value < 100 else 1),
                 "met": None if required is None else value >= required,
                 "by": f"{row.backend}/{row.variant} ({row.mode}{', ' + row.preset if row.preset else ''})",
                 "p50_ms": round(row.p50_ms, 4), "p99_ms": round(row.p99_ms, 4)}
        if target.get("bound"):
            entry.update(_bound(report, row) or {})
        out.append(entry)
    for m in report.measurements:
        if not m.memory_constant:
            out.append({"target": f"memory constant over the stream ({m.backend}/{m.variant} {m.config} {m.mode})",
                        "required": m.memory_start, "measured": m.memory_end, "met": False,
                        "by": f"{m.backend}/{m.variant}"})
    return out


def fail_below(report: Report, fps: float) -> list[Measurement]:
    """Kernel rows (not the reference, not comparison engines) below ``fps`` at the paper setting,
    host frames, one stream: the stream pipeline and every whole-detector row."""
    paper = paper_config()
    return [m for m in report.measurements
            if is_kernel(m) and m.config == paper and m.batch == 1 and m.frames == "host"
            and m.mode in ("pipeline", "detector") and m.fps < fps]
