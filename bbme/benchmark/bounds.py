"""What a frame must cost whatever the kernel, and the GPU bound model of ``bench/NOTES.md``."""

from __future__ import annotations

from .specs import BenchConfig, bound_model

__all__ = ["work_per_frame", "gpu_bound"]


def work_per_frame(config: BenchConfig) -> dict:
    """The unavoidable work of one frame at ``config``.

    Returns
    -------
    dict
        ``abs_diffs``: absolute differences of the exhaustive search (only
        candidates inside the previous frame); ``bytes``: device memory
        traffic with the frame already on the device (read the BGR frame,
        write the processed frame, read the previous one, write and read
        back the motion field); ``input_bytes``: the frame itself, what host
        frames move across the bus.
    """
    g = config.geometry
    s, r = g.block_size, g.search_range
    candidates = sum(1 for j in range(g.grid_width) for m in range(-r, r + 1)
                     if 0 <= j * s - m and j * s - m + s <= g.proc_width)
    proc = g.proc_height * g.proc_width
    grid = g.grid_height * g.grid_width
    frame = g.height * g.width * g.channels
    return {"abs_diffs": candidates * g.grid_height * s * s, "bytes": frame + 2 * proc + 2 * 4 * grid,
            "input_bytes": frame}


def gpu_bound(config: BenchConfig, batch: int = 1, *, copy_bytes_s: float | None = None,
              model: dict | None = None) -> dict:
    """Bounds of one call of ``batch`` frames on an H100-class GPU (``bench/specs/bounds.json``).

    Parameters
    ----------
    config : BenchConfig
    batch : int
        Frames per call.
    copy_bytes_s : float or None
        Host-to-device bandwidth of pinned memory (measured); default the model's.
    model : dict or None
        The model's constants; default ``bench/specs/bounds.json``.

    Returns
    -------
    dict
        Microseconds a call: ``memory_us``, ``compute_us`` (INT32 arithmetic),
        ``launch_us``, ``copy_us`` (the input across the bus); and frames a
        second: ``launch_bound_fps`` (launches alone), ``copy_bound_fps`` (the
        input copy alone), ``bound_fps`` (memory and launches, frames on the
        device), ``bound_fps_with_compute`` (the larger of memory and
        arithmetic, and launches), ``host_bound_fps`` (``bound_fps``'s time
        plus the input copy, host frames, no overlap).
    """
    model = bound_model() if model is None else model
    copy_bytes_s = model["pinned_copy_bytes_s"] if copy_bytes_s is None else copy_bytes_s
    work = work_per_frame(config)
    memory_s = batch * work["bytes"] / model["memory_bytes_s"]
    compute_s = batch * work["abs_diffs"] * model["ops_per_abs_diff"] / model["int32_ops_s"]
    launch_s = model["launches_per_call"] * model["launch_s"]
    copy_s = batch * work["input_bytes"] / copy_bytes_s
    return {"batch": batch, "memory_us": memory_s * 1e6, "compute_us": compute_s * 1e6, "launch_us": launch_s * 1e6,
            "copy_us": copy_s * 1e6, "copy_bytes_s": copy_bytes_s,
            "launch_bound_fps": batch / launch_s, "copy_bound_fps": batch / copy_s,
            "bound_fps": batch / (memory_s + launch_s),
            "bound_fps_with_compute": batch / (max(memory_s, compute_s) + launch_s),
            "host_bound_fps": batch / (memory_s + launch_s + copy_s)}
