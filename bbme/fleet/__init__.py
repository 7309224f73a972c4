"""Fleets of recordings: many clips on every core and GPU of a machine, or across a Ray cluster.

:func:`run_batch` (``bbme batch``) runs every recording through the
detector, one unit of work per recording (or per segment of one), on worker
processes here (:mod:`~bbme.fleet.local`) or actors of a Ray cluster
(:mod:`~bbme.fleet.ray_engine`), restartably: a rerun skips what is
complete. See docs/FLEET.md.
"""

from .batch import ENGINES, BatchError, BatchReport, run_batch
from ..devices import Device, assign_streams, registry_devices, stream_devices, usable_cores, visible_gpus, worker_devices
from .inputs import Recording, discover, recording_id
from .schedule import Event
from .work import Layout, Unit, plan_units

__all__ = ["run_batch", "BatchReport", "BatchError", "ENGINES", "discover", "Recording", "recording_id", "Unit",
           "plan_units", "Layout", "Event", "Device", "registry_devices", "visible_gpus", "usable_cores",
           "worker_devices", "assign_streams", "stream_devices"]
