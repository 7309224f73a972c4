"""What ``bbme detect`` tells while and after it runs: the progress bar, JSON lines on standard
output, and the end summary (speed, latency, obstacles, decisions)."""

from __future__ import annotations

import json
import math
import os
import sys
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from tqdm import tqdm

from ..steering import Decision

__all__ = ["Stats", "progress_bar", "StdoutJsonLines", "StdoutClosed", "PROGRESS_DELAY_S"]

#: The bar appears only once a run has lasted this long (seconds), and only on a terminal.
PROGRESS_DELAY_S = 0.5


def progress_bar(total: int | None, *, enabled: bool, stream=None) -> tqdm:
    """A tqdm bar on ``stream`` (stderr), drawn only on a terminal and only once a run lasts.

    Its rate is frames per second of the whole loop (decoding, detection,
    drawing, writing).
    """
    stream = stream if stream is not None else sys.stderr
    on_terminal = getattr(stream, "isatty", lambda: False)()
    return tqdm(total=total, file=stream, disable=not (enabled and on_terminal), delay=PROGRESS_DELAY_S,
                mininterval=0.1, unit="frame", dynamic_ncols=True, leave=True)


@dataclass
class Stats:
    """Per-frame detector times and latencies (seconds), obstacle counts and decisions."""

    times: list[float] = field(default_factory=list)
    latencies: list[float] = field(default_factory=list)
    obstacles: list[int] = field(default_factory=list)
    decisions: Counter = field(default_factory=Counter)

    @property
    def frames(self) -> int:
        return len(self.times)

    def add(self, *, seconds: float, latency_s: float, obstacles: int, decision) -> None:
        self.times.append(seconds)
        self.latencies.append(latency_s)
        self.obstacles.append(obstacles)
        self.decisions[str(decision)] += 1

    def mean_fps(self) -> float:
        total = sum(self.times)
        return self.frames / total if total > 0 else math.inf

    def worst_fps(self) -> float:
        worst = max(self.times, default=0.0)
        return 1.0 / worst if worst > 0 else math.inf

    def latency_ms(self, percentile: float) -> float:
        """A percentile (0-100) of the latency from frame in to decision out, in milliseconds."""
        if not self.latencies:
            return math.nan
        return float(np.percentile(self.latencies, percentile)) * 1e3

    def speed_line(self, backend: str, variant: str, elapsed: float) -> str:
        line = (f"bbme: {self.frames} frames on {backend} ({variant}): mean {self.mean_fps():.1f} fps, "
                f"worst {self.worst_fps():.1f} fps (detector time)")
        if self.latencies:
            line += (f"; latency p50 {self.latency_ms(50):.1f} ms, p99 {self.latency_ms(99):.1f} ms "
                     f"(frame in to decision out)")
        return line + f"; {elapsed:.1f} s in all"

    def detection_line(self) -> str:
        """Obstacles per frame and how often each decision was taken."""
        counts = self.obstacles or [0]
        with_any = sum(1 for n in counts if n)
        decisions = ", ".join(f"{d.value} {self.decisions.get(d.value, 0)}" for d in Decision)
        return (f"bbme: obstacles per frame: mean {np.mean(counts):.2f}, max {max(counts)} "
                f"({with_any} of {self.frames} frames with any); decisions: {decisions}")


class StdoutClosed(Exception):
    """Whoever read standard output stopped (``| head``)."""


class StdoutJsonLines:
    """JSON lines on standard output, each flushed whole; the interface of ``JsonLinesWriter``."""

    path = "standard output"

    def __init__(self, stream=None):
        self._stream = stream if stream is not None else sys.stdout
        self.lines_written = 0

    def write(self, record: dict) -> None:
        try:
            self._stream.write(json.dumps(record, separators=(",", ":")) + "\n")
            self._stream.flush()
        except BrokenPipeError:
            # Nothing more can be written; point the descriptor at /dev/null so the
            # interpreter's own flush at exit does not fail again.
            try:
                os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
            except (OSError, ValueError, AttributeError):
                pass
            raise StdoutClosed(f"standard output closed after {self.lines_written} lines") from None
        self.lines_written += 1

    def close(self) -> None:
        """Standard output stays open; nothing to finalise."""
