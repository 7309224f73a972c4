"""What both engines share: the queue of units, their attempts, and the events a run reports.

A unit that fails where another worker may succeed (its worker died, its
device faulted) goes back into the queue, to be given to a worker that has
not tried it yet while there is one, at most ``retries`` times; then, or on
a failure no retry mends, it is failed with every reason.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable

from ..params import check_int
from .work import Unit

__all__ = ["Event", "Queue", "Outcome", "Failure"]


@dataclass(frozen=True)
class Event:
    """Something a worker did, for progress bars and tests.

    ``kind``: ``"started"`` (a worker took ``unit``), ``"frames"`` (``frames``
    more results of ``unit``), ``"done"``, ``"failed"`` (``message`` says
    why), ``"died"`` (the worker's process ended; ``message`` says how),
    ``"warning"`` (a warning the worker's detector gave, in ``message``).
    """

    kind: str
    worker: str
    device: str = ""
    pid: int | None = None
    unit: str | None = None
    frames: int = 0
    message: str = ""


@dataclass
class Failure:
    """A unit that could not be done: every attempt's reason."""

    unit: Unit
    reasons: list[str]

    @property
    def reason(self) -> str:
        return self.reasons[-1] if len(self.reasons) == 1 else \
            "; ".join(f"attempt {i}: {r}" for i, r in enumerate(self.reasons, start=1))


@dataclass
class Outcome:
    """What an engine did: the summaries of the units done, the failures, the attempts per unit."""

    done: dict[str, dict] = field(default_factory=dict)
    failed: dict[str, Failure] = field(default_factory=dict)
    attempts: dict[str, int] = field(default_factory=dict)
    interrupted: bool = False


class Queue:
    """The units still to do, and how each attempt went."""

    def __init__(self, units: list[Unit], *, retries: int = 2):
        self.retries = check_int("retries", retries, minimum=0)
        self._pending = deque(units)
        self._tried: dict[str, set[str]] = {}
        self._reasons: dict[str, list[str]] = {}
        self.outcome = Outcome()
        self._running = 0

    @property
    def pending(self) -> int:
        return len(self._pending)

    @property
    def finished(self) -> bool:
        return not self._pending and not self._running

    def take(self, worker: str, *, others: bool) -> Unit | None:
        """The next unit for ``worker``; ``others``: whether other workers are there to take the units it tried."""
        for unit in self._pending:
            if not others or worker not in self._tried.get(unit.id, ()):
                self._pending.remove(unit)
                self._tried.setdefault(unit.id, set()).add(worker)
                self.outcome.attempts[unit.id] = self.outcome.attempts.get(unit.id, 0) + 1
                self._running += 1
                return unit
        return None

    def done(self, unit: Unit, summary: dict) -> None:
        self._running -= 1
        summary = {**summary, "attempts": self.outcome.attempts[unit.id], "retried_after": self._reasons.get(unit.id, [])}
        self.outcome.done[unit.id] = summary

    def failed(self, unit: Unit, reason: str, *, retry: bool) -> bool:
        """Record a failed attempt; True when the unit goes back into the queue."""
        self._running -= 1
        reasons = self._reasons.setdefault(unit.id, [])
        reasons.append(reason)
        if retry and self.outcome.attempts[unit.id] <= self.retries:
            self._pending.appendleft(unit)
            return True
        self.outcome.failed[unit.id] = Failure(unit, list(reasons))
        return False

    def abandon(self, reason: str) -> None:
        """Fail every unit still waiting (no worker is left to take it)."""
        while self._pending:
            unit = self._pending.popleft()
            reasons = self._reasons.get(unit.id, []) + [reason]
            self.outcome.failed[unit.id] = Failure(unit, reasons)


Listener = Callable[[Event], None]
