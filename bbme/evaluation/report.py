"""Tables of an :class:`~bbme.evaluation.runner.Evaluation`: for the terminal and as Markdown."""

from __future__ import annotations

from tabulate import tabulate

from .losses import FATES
from .metrics import LABEL_NAMES

__all__ = ["COLUMNS", "metric_cells", "overall_table", "sequence_table", "group_table", "label_table",
           "losses_table", "markdown"]

#: (header, metric key, format) of every numeric column.
COLUMNS = (
    ("recall", "recall", "rate"),
    ("precision", "precision", "rate"),
    ("false alarms", "false_alarm_rate", "rate"),
    ("top-1", "top1_hit_rate", "rate"),
    ("centre err %W", "centre_error_fraction", "percent"),
    ("steer agree", "steering_agreement", "rate"),
    ("changes/s", "changes_per_s", "rate"),
    ("spurious/s", "spurious_changes_per_s", "rate"),
    ("delay fr", "delay_frames_mean", "one"),
    ("missed", "missed_tracks", "count"),
    ("fps", "fps", "fps"),
)

_MISSING = "-"


def _format(value, kind: str) -> str:
    if value is None:
        return _MISSING
    if kind == "rate":
        return f"{value:.2f}"
    if kind == "percent":
        return f"{100 * value:.1f}"
    if kind == "one":
        return f"{value:.1f}"
    if kind == "fps":
        return f"{value:.0f}" if value >= 100 else f"{value:.1f}"
    return str(value)


def metric_cells(metrics: dict) -> list[str]:
    """One formatted cell per :data:`COLUMNS` entry of ``metrics`` (a missing value as a dash)."""
    return [_format(metrics.get(key), kind) for _, key, kind in COLUMNS]


def _headers(*first: str) -> list[str]:
    return [*first, *(header for header, _, _ in COLUMNS)]


def overall_table(evaluation, *, pooled: bool = False, tablefmt: str = "simple") -> str:
    """One row per configuration: the mean over sequences (or, with ``pooled``, over all frames)."""
    which = "pooled" if pooled else "mean"
    rows = [[name, entry[which]["sequences"], *metric_cells(entry[which])]
            for name, entry in evaluation.overall.items()]
    return tabulate(rows, headers=_headers("configuration", "seqs"), tablefmt=tablefmt, disable_numparse=True)


def group_table(evaluation, group: str, *, tablefmt: str = "simple") -> str:
    """One row per configuration and value of ``group`` (``"by_kind"`` or ``"by_camera"``), means over sequences."""
    rows = []
    for name, entry in evaluation.overall.items():
        for value, summary in entry[group].items():
            rows.append([name, value or _MISSING, summary["mean"]["sequences"], *metric_cells(summary["mean"])])
    label = "kind" if group == "by_kind" else "camera"
    return tabulate(rows, headers=_headers("configuration", label, "seqs"), tablefmt=tablefmt,
                    disable_numparse=True)


def label_table(evaluation, *, tablefmt: str = "simple") -> str:
    """One row per configuration: recall of the true boxes of each motion label, means over sequences."""
    names = list(LABEL_NAMES.values())
    rows = [[name, *(_format(entry["mean"]["recall_by_label"][label], "rate") for label in names)]
            for name, entry in evaluation.overall.items()]
    return tabulate(rows, headers=["configuration", *names], tablefmt=tablefmt, disable_numparse=True)


def losses_table(evaluation, *, tablefmt: str = "simple") -> str | None:
    """One row per configuration: the share of the true boxes of each fate, pooled over all frames.

    ``None`` when the evaluation recorded no fates (``evaluate(..., losses=False)``).
    """
    rows = []
    for name, entry in evaluation.overall.items():
        shares = entry["pooled"]["fates"]
        if shares is None:
            continue
        rows.append([name, entry["pooled"]["truth_boxes"], *(f"{shares.get(f, 0.0):.2f}" for f in FATES)])
    if not rows:
        return None
    return tabulate(rows, headers=["configuration", "true boxes", *FATES], tablefmt=tablefmt, disable_numparse=True)


def sequence_table(evaluation, *, tablefmt: str = "simple") -> str:
    """One row per sequence and configuration."""
    rows = []
    for run in sorted(evaluation.runs, key=lambda r: (list(evaluation.sequences).index(r.sequence),
                                                        list(evaluation.configurations).index(r.configuration))):
        seq = evaluation.sequences[run.sequence]
        rows.append([run.sequence, seq["kind"], seq["camera"] or _MISSING, run.configuration,
                     *metric_cells(run.metrics)])
    return tabulate(rows, headers=_headers("sequence", "kind", "camera", "configuration"), tablefmt=tablefmt,
                    disable_numparse=True)


def _argument(name: str, value) -> str:
    """One ``bbme.Detector`` argument; a preset given as its fields reads as what it changes in its base."""
    if name == "preset" and isinstance(value, dict):
        from ..presets import PRESETS

        def changes(base):
            return [f"{k}={v!r}" for k, v in value.items()
                    if k not in ("name", "description") and getattr(base, k) != v]

        base = min(PRESETS.values(), key=lambda preset: len(changes(preset)))
        changed = ", ".join(changes(base))
        return f"preset={base.name!r} with {changed}" if changed else f"preset={base.name!r}"
    return f"{name}={value!r}"


def _configurations(evaluation) -> str:
    rows = [[name, c["description"], ", ".join(_argument(k, v) for k, v in c["detector"].items()) or "(none)",
             ", ".join(sorted({f"{r.backend} ({r.variant})" for r in evaluation.runs if r.configuration == name}))]
            for name, c in evaluation.configurations.items()]
    return tabulate(rows, headers=["configuration", "what", "bbme.Detector arguments", "ran on"],
                    tablefmt="github", disable_numparse=True)


def markdown(evaluation, *, per_sequence: bool = True) -> str:
    """A Markdown report: configurations, overall means and pooled numbers, groups, and per-sequence rows."""
    s = evaluation.settings
    parts = [
        "# Evaluation",
        "",
        f"{len(evaluation.sequences)} sequences, {len(evaluation.configurations)} configurations; a match needs a "
        f"horizontal IoU of at least {s['min_iou']:g}; steering with path width {s['path_width']:g} and margin "
        f"{s['margin']:g}. Definitions: docs/EVALUATION.md. '{_MISSING}': undefined (a zero denominator). "
        f"'centre err %W': the centre column's error as a percentage of the image width; 'delay fr': frames "
        f"from a track's first frame to its first match; 'missed': tracks never matched.",
        "",
        "## Configurations", "", _configurations(evaluation), "",
        "## Overall (mean over sequences, each counting once)", "", overall_table(evaluation, tablefmt="github"), "",
        "## Overall (pooled over all frames)", "", overall_table(evaluation, pooled=True, tablefmt="github"), "",
        "## Recall by motion label (mean over sequences)", "", label_table(evaluation, tablefmt="github"), "",
        "## By kind", "", group_table(evaluation, "by_kind", tablefmt="github"), "",
        "## By camera motion", "", group_table(evaluation, "by_camera", tablefmt="github"), "",
    ]
    losses = losses_table(evaluation, tablefmt="github")
    if losses is not None:
        parts += ["## Where the true boxes went (pooled over all frames)", "",
                  "The first stage that did not carry each true box on (docs/EVALUATION.md); 'reported' is "
                  "the pooled recall.", "", losses, ""]
    if per_sequence:
        parts += ["## Per sequence", "", sequence_table(evaluation, tablefmt="github"), ""]
    return "\n".join(parts)
