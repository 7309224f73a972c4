"""The local engine: one worker process per device slot of this machine.

Each worker is a process of its own (started with ``spawn``: no state of
the parent, no forked device context), bound to one device for its life,
taking one unit at a time through a pipe and answering with progress and
the unit's summary. The parent watches every worker's process: a worker
that dies (killed, crashed in a driver) has its unit given to another
worker (:class:`~bbme.fleet.schedule.Queue`) and is replaced by a fresh
process on the same device; a worker whose device faults is replaced too.
A slot replaced more than :data:`MAX_RESTARTS` times is retired.

Ctrl-C reaches the workers too (one process group); they ignore it and the
parent ends them, so that what is complete stays and what is not is redone
by the next run.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import warnings
from multiprocessing.connection import wait

from ..sources import quiet_opencv
from .runner import classify, process_unit
from .schedule import Event, Listener, Outcome, Queue
from .work import Unit

__all__ = ["run_local", "MAX_RESTARTS"]

#: Times a worker slot is replaced (after its process died or its device faulted) before it is retired.
MAX_RESTARTS = 3


def _worker_main(conn, name: str, device: str, options: dict, out_dir: str) -> None:
    """A worker process: units in, ``("frames" | "done" | "failed", ...)`` messages out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides what Ctrl-C stops
    quiet_opencv()

    def show(message, *rest, **kw):
        conn.send(("warning", str(message)))

    warnings.showwarning = show
    conn.send(("ready", os.getpid()))
    while True:
        unit = conn.recv()
        if unit is None:
            return
        try:
            summary = process_unit(unit, options=options, backend=device, out_dir=out_dir, worker=name,
                                   on_frames=lambda n: conn.send(("frames", n)))
        except Exception as exc:  # every failure goes back to the parent, which decides
            failure = classify(exc)
            conn.send(("failed", str(failure), failure.retry))
        else:
            conn.send(("done", summary))


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


class _Slot:
    """One worker slot: its device, its current process and the unit it holds."""

    def __init__(self, name: str, device: str):
        self.name, self.device = name, device
        self.process = self.conn = None
        self.pid: int | None = None
        self.unit: Unit | None = None
        self.ready = False
        self.restarts = 0
        self.retired = False

    def start(self, context, options: dict, out_dir: str) -> None:
        parent, child = context.Pipe()
        self.process = context.Process(target=_worker_main, args=(child, self.name, self.device, options, out_dir),
                                       name=f"bbme-batch {self.name}", daemon=True)
        # Started with Ctrl-C ignored, which the new interpreter inherits: a Ctrl-C while it is still
        # importing must not print a worker's traceback; the parent decides what Ctrl-C stops.
        held = signal.signal(signal.SIGINT, signal.SIG_IGN) if _main_thread() else None
        try:
            self.process.start()
        finally:
            if held is not None:
                signal.signal(signal.SIGINT, held)
        child.close()
        self.conn, self.pid, self.unit, self.ready = parent, self.process.pid, None, False

    def stop(self, *, kill: bool = False) -> None:
        if self.process is None:
            return
        if kill:
            self.process.kill()
        else:
            try:
                self.conn.send(None)
            except OSError:
                pass
        self.process.join(timeout=None if not kill else 10)
        if self.process.is_alive():
            self.process.kill()
            self.process.join()
        self.conn.close()
        self.process = None

    @property
    def alive(self) -> bool:
        return self.process is not None and not self.retired


def _how_it_ended(code: int | None) -> str:
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit status {code}"


def run_local(units: list[Unit], *, devices: list[str], options: dict, out_dir, retries: int = 2,
              on_event: Listener | None = None) -> Outcome:
    """Run ``units`` on one worker process per entry of ``devices``.

    Parameters
    ----------
    units : list of Unit
    devices : list of str
        One backend name per worker (:func:`bbme.devices.worker_devices`).
    options : dict
        Detector keyword arguments (see :func:`bbme.fleet.runner.process_unit`).
    out_dir : path
        The batch folder.
    retries : int
        Further attempts of a unit whose worker died or whose device faulted.
    on_event : callable or None
        Gets every :class:`~bbme.fleet.schedule.Event`, in the parent process.

    Returns
    -------
    Outcome
        ``interrupted`` after Ctrl-C, when the workers are ended at once.
    """
    queue = Queue(units, retries=retries)
    if not units:
        return queue.outcome
    emit = on_event or (lambda event: None)
    context = multiprocessing.get_context("spawn")
    out_dir = os.fspath(out_dir)
    per_device: dict[str, int] = {}
    slots = []
    for device in devices:
        slots.append(_Slot(f"{device}#{per_device.get(device, 0)}", device))
        per_device[device] = per_device.get(device, 0) + 1

    def restart(slot: _Slot) -> None:
        if slot.restarts >= MAX_RESTARTS:
            slot.retired = True
            emit(Event("died", slot.name, slot.device, slot.pid,
                       message=f"worker {slot.name} retired after {slot.restarts} restarts"))
        elif not queue.finished:
            slot.restarts += 1
            slot.start(context, options, out_dir)

    try:
        for slot in slots[:max(1, len(units))]:
            slot.start(context, options, out_dir)
        slots = [s for s in slots if s.process is not None]
        while not queue.finished:
            live = [s for s in slots if s.alive]
            if not live:
                queue.abandon("no worker left: every worker slot was retired")
                break
            for slot in live:
                if slot.ready and slot.unit is None and queue.pending:
                    unit = queue.take(slot.name, others=len(live) > 1)
                    if unit is not None:
                        slot.unit = unit
                        slot.conn.send(unit)
                        emit(Event("started", slot.name, slot.device, slot.pid, unit.id))
            handles = {s.conn: s for s in live}
            handles.update({s.process.sentinel: s for s in live})
            for handle in wait(list(handles), timeout=0.5):
                slot = handles[handle]
                if handle is slot.conn:
                    _receive(slot, queue, emit, restart)
                elif slot.process is not None and not slot.process.is_alive():
                    _died(slot, queue, emit, restart)
    except KeyboardInterrupt:
        queue.outcome.interrupted = True
        for slot in slots:
            slot.stop(kill=True)
        return queue.outcome
    for slot in slots:
        slot.stop()
    return queue.outcome


def _receive(slot: _Slot, queue: Queue, emit, restart) -> None:
    """Handle what ``slot``'s worker sent, if anything is left in its pipe."""
    while slot.process is not None and slot.conn.poll():
        try:
            message = slot.conn.recv()
        except (EOFError, OSError):
            return  # the process ended; its sentinel tells
        kind = message[0]
        if kind == "ready":
            slot.ready, slot.pid = True, message[1]
        elif kind == "warning":
            emit(Event("warning", slot.name, slot.device, slot.pid, slot.unit.id if slot.unit else None,
                       message=message[1]))
        elif kind == "frames":
            emit(Event("frames", slot.name, slot.device, slot.pid, slot.unit.id, frames=message[1]))
        elif kind == "done":
            unit, slot.unit = slot.unit, None
            queue.done(unit, message[1])
            emit(Event("done", slot.name, slot.device, slot.pid, unit.id))
        elif kind == "failed":
            unit, slot.unit = slot.unit, None
            reason, retry = f"{message[1]} (on {slot.name})", message[2]
            queue.failed(unit, reason, retry=retry)
            emit(Event("failed", slot.name, slot.device, slot.pid, unit.id, message=reason))
            if retry:  # a device that faulted gets a fresh process, and so a fresh context
                slot.stop(kill=True)
                restart(slot)
                return


def _died(slot: _Slot, queue: Queue, emit, restart) -> None:
    _receive(slot, queue, emit, restart)  # a summary sent just before the end still counts
    if slot.process is None or slot.process.is_alive():
        return  # replaced meanwhile
    how = _how_it_ended(slot.process.exitcode)
    slot.process.join()
    slot.conn.close()
    slot.process = None
    message = f"worker {slot.name} (pid {slot.pid}) {how}"
    if slot.unit is not None:
        unit, slot.unit = slot.unit, None
        queue.failed(unit, f"{message} while on {unit.id}", retry=True)
    emit(Event("died", slot.name, slot.device, slot.pid, message=message))
    restart(slot)
