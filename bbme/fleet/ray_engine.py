"""The Ray engine: one long-lived actor per GPU or per CPU slot of a Ray cluster.

Each actor is a process of its own on some node of the cluster, bound to
its device for its life (Ray gives a GPU actor its card through
``CUDA_VISIBLE_DEVICES``), so kernels are compiled once per actor and
reused by every recording it runs. The driver hands out the units one at a
time to whichever actor is free (:class:`~bbme.fleet.schedule.Queue`), the
actors write the results into the batch folder themselves (it must be a
path every node sees, as must the recordings), and the driver polls each
busy actor for its progress. An actor that dies is restarted by Ray (up to
:data:`~bbme.fleet.local.MAX_RESTARTS` times) and its unit given to another
actor; Ray's own task retries are off, so each attempt is counted here.

Ray is optional: ``pip install 'bbme[ray]'``.
"""

from __future__ import annotations

import os
import socket
import threading
import time
import warnings

from ..devices import worker_devices
from .local import MAX_RESTARTS
from .runner import classify, process_unit
from .schedule import Event, Listener, Outcome, Queue
from .work import Unit

__all__ = ["run_ray", "RayUnavailableError", "INSTALL_HINT", "import_ray"]

INSTALL_HINT = "pip install 'bbme[ray]'"
#: How often the driver asks busy actors how far they are (seconds).
POLL_S = 0.1


class RayUnavailableError(RuntimeError):
    """Ray is not installed, or the cluster cannot be reached."""


def import_ray():
    """The ``ray`` module, or :class:`RayUnavailableError` saying what to install."""
    try:
        import ray
    except ImportError as exc:
        raise RayUnavailableError(f"--engine ray needs Ray ({exc}); {INSTALL_HINT}") from None
    return ray


class FleetWorker:
    """The actor: a device of its own, one unit at a time, and its progress for the driver to poll."""

    def __init__(self, backend: str, options: dict, out_dir: str, name: str):
        self.options, self.out_dir, self.name = options, out_dir, name
        (self.device,), _ = worker_devices(backend, workers=1)
        self._lock = threading.Lock()
        self._unit: str | None = None
        self._frames = 0

    def describe(self) -> dict:
        return {"pid": os.getpid(), "node": socket.gethostname(), "device": self.device}

    def progress(self) -> tuple[int, str | None, int]:
        with self._lock:
            return os.getpid(), self._unit, self._frames

    def _count(self, frames: int) -> None:
        with self._lock:
            self._frames += frames

    def run(self, unit: Unit) -> tuple:
        with self._lock:
            self._unit, self._frames = unit.id, 0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                summary = process_unit(unit, options=self.options, backend=self.device, out_dir=self.out_dir,
                                       worker=f"{self.name} {socket.gethostname()}:{self.device}",
                                       on_frames=self._count)
                answer = ("done", summary)
            except Exception as exc:
                failure = classify(exc)
                answer = ("failed", str(failure), failure.retry)
        with self._lock:
            self._unit = None
        return answer + (tuple(str(w.message) for w in caught),)


def _slots(ray, backend: str, workers: int | None) -> tuple[int, dict]:
    """How many actors, and the resources each asks for."""
    resources = ray.cluster_resources()
    gpus = int(resources.get("GPU", 0))
    if gpus and backend in ("auto", "warp", "opencl"):
        count = workers or gpus
        return count, {"num_gpus": min(1.0, gpus / count), "num_cpus": 1}
    return workers or max(1, int(resources.get("CPU", 1))), {"num_cpus": 1}


def run_ray(units: list[Unit], *, options: dict, out_dir, backend: str = "auto", workers: int | None = None,
            address: str | None = None, num_cpus: int | None = None, retries: int = 2,
            on_event: Listener | None = None) -> Outcome:
    """Run ``units`` on the actors of a Ray cluster.

    Parameters
    ----------
    units, options, out_dir, retries, on_event
        As for :func:`bbme.fleet.local.run_local`.
    backend : str
        ``"auto"`` or a family: GPU actors where the cluster has GPUs, else CPU
        actors; a device name: CPU-slot actors on that device.
    workers : int or None
        Actors to start (default: one per GPU of the cluster, else one per CPU).
    address : str or None
        ``"auto"`` or ``"HOST:PORT"`` of a running cluster; ``None`` starts a
        local one for this run (of ``num_cpus`` CPUs, default all), stopped at
        its end.
    """
    ray = import_ray()
    queue = Queue(units, retries=retries)
    if not units:
        return queue.outcome
    emit = on_event or (lambda event: None)
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(address=address, num_cpus=num_cpus if address is None else None, include_dashboard=False,
                     log_to_driver=False, logging_level="warning", configure_logging=True)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise RayUnavailableError(f"cannot reach the Ray cluster at {address}: {exc}") from None
    try:
        return _drive(ray, queue, units, options=options, out_dir=os.fspath(out_dir), backend=backend,
                      workers=workers, emit=emit)
    finally:
        if started_here:
            ray.shutdown()


def _drive(ray, queue: Queue, units, *, options, out_dir, backend, workers, emit) -> Outcome:
    count, resources = _slots(ray, backend, workers)
    actor_class = ray.remote(FleetWorker)
    names = [f"ray#{i}" for i in range(min(count, len(units)))]
    actors = [actor_class.options(max_restarts=MAX_RESTARTS, max_task_retries=0, max_concurrency=2,
                                  **resources).remote(backend, options, out_dir, name) for name in names]
    info = dict(zip(names, ray.get([a.describe.remote() for a in actors])))
    deaths = {name: 0 for name in names}
    running: dict = {}  # ObjectRef -> (name, unit)
    seen: dict[str, int] = {}
    idle = list(names)
    try:
        while not queue.finished:
            live = [n for n in names if deaths[n] <= MAX_RESTARTS]
            if not live:
                queue.abandon("no worker left: every actor died too often")
                break
            for name in [n for n in idle if n in live]:
                unit = queue.take(name, others=len(live) > 1)
                if unit is None:
                    continue
                idle.remove(name)
                actor = actors[names.index(name)]
                running[actor.run.remote(unit)] = (name, unit)
                seen[unit.id] = 0
                emit(Event("started", name, info[name]["device"], info[name]["pid"], unit.id))
            if not running:
                time.sleep(POLL_S)
                continue
            ready, _ = ray.wait(list(running), num_returns=1, timeout=POLL_S)
            for ref in ready:
                name, unit = running.pop(ref)
                idle.append(name)
                _finish(ray, ref, name, unit, queue, info, deaths, seen, emit)
            _poll(ray, actors, names, running, info, seen, emit)
    except KeyboardInterrupt:
        queue.outcome.interrupted = True
    finally:
        for actor in actors:
            ray.kill(actor, no_restart=True)
    return queue.outcome


def _finish(ray, ref, name, unit, queue, info, deaths, seen, emit) -> None:
    device, pid = info[name]["device"], info[name]["pid"]
    try:
        answer = ray.get(ref)
    except (ray.exceptions.RayActorError, ray.exceptions.ActorUnavailableError) as exc:
        deaths[name] += 1
        first_line = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        message = f"worker {name} (pid {pid}) died while on {unit.id}: {type(exc).__name__}: {first_line}"
        queue.failed(unit, message, retry=True)
        emit(Event("died", name, device, pid, unit.id, message=message))
        return
    for text in answer[-1]:
        emit(Event("warning", name, device, pid, unit.id, message=text))
    left = answer[1]["results"] - seen.get(unit.id, 0) if answer[0] == "done" else 0
    if left > 0:
        emit(Event("frames", name, device, pid, unit.id, frames=left))
    if answer[0] == "done":
        queue.done(unit, answer[1])
        emit(Event("done", name, device, pid, unit.id))
    else:
        reason = f"{answer[1]} (on {name})"
        queue.failed(unit, reason, retry=answer[2])
        emit(Event("failed", name, device, pid, unit.id, message=reason))


def _poll(ray, actors, names, running, info, seen, emit) -> None:
    """Ask every busy actor how far it is; report the new frames."""
    busy = {name for name, _ in running.values()}
    for name in busy:
        try:
            pid, unit_id, frames = ray.get(actors[names.index(name)].progress.remote(), timeout=5)
        except Exception:  # a dead or restarting actor: its run call tells
            continue
        info[name]["pid"] = pid
        if unit_id is not None and frames > seen.get(unit_id, 0):
            emit(Event("frames", name, info[name]["device"], pid, unit_id, frames=frames - seen[unit_id]))
            seen[unit_id] = frames
