"""The ``candidates`` Warp block search: the candidates of a block shared out over the lanes of a thread block.

One thread block handles ``chunk`` consecutive blocks of one block row of one
stream. It stages the S rows of the current frame under those blocks, and the
strip of the previous frame that all their candidates reach, in shared-memory
tiles once. Its lanes then share the work out as *tasks*: task ``(i, k)``
computes the SADs of ``per_lane`` adjacent candidate positions of block ``i``
of the chunk, starting at the block's ``k * per_lane``-th position inside the
frame. A task slides a window of ``per_lane`` previous-frame pixels along each
row, so each shared-memory read serves ``per_lane`` candidates.

Each task packs its best candidate into one integer *key*,
``key = (SAD << rank_bits) | rank`` with ``rank = motion_rank(motion)``
(``2|m| - (m < 0)``, below ``2 ** rank_bits``), so that the smallest key is the
lexicographically smallest (SAD, rank): exactly the candidate the reference's
strict-improvement scan in tie-break order keeps. The keys go into a shared
(chunk, lanes) tile, one row per block, and ``wp.tile_reduce(wp.min, ...,
axis=1)`` leaves each block's winner; the key's two fields are its cost and
(through the rank) its motion. Keys are int32 when every key fits, else int64.

Tile shapes and the lane split are compile-time constants, so a kernel is
built (and compiled once, then cached) per :class:`CandidateLayout`. On a GPU
a thread block has a lane per task (``threads >= chunk * lanes`` where the
tasks fit :data:`MAX_THREADS`); on the CPU one lane runs every task of its
thread block in turn.

For a confidence stream (``CandidateLayout.confidence``, a compile-time
switch: the other streams' kernel holds none of it) each task scatters the
keys of all its candidate positions, not only its best, into a shared (chunk,
lanes * per_lane) tile; the block-wide minimum of that tile is the same
winner. A second pass over the same tasks then reads the keys back, takes the
least SAD of those more than one pixel from the winner, and a second
block-wide minimum gives the runner-up (step 4b): a minimum over exact SADs,
whatever the order, so exact; no SAD is computed twice.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import warp as wp

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

#: Shared memory one thread block may use for its tiles, in bytes (as the tiled
#: search: below the 48 KiB every CUDA device allows without opting in).
SHARED_BUDGET = 32 * 1024
#: Adjacent candidates per task: each pixel of the previous frame read from
#: shared memory serves this many SADs, each of the current frame as many.
PER_LANE = 4
#: Largest thread block a GPU launch uses (tasks beyond it loop over the lanes).
MAX_THREADS = 256
#: Most blocks one thread block handles.
MAX_CHUNK = 64
WARP_SIZE = 32
#: Largest SAD of one pixel.
PIXEL_MAX = 255
INT32_MAX = 2**31 - 1
INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class CandidateLayout:
    """How :func:`match_candidates_kernel` splits a geometry's search.

    Attributes
    ----------
    chunk : int
        Blocks (of one block row) per thread block.
    lanes : int
        Tasks per block: ``ceil((2 * reach + 1) / per_lane)``.
    per_lane : int
        Adjacent candidate positions per task.
    strip_width : int
        Previous-frame columns that hold every candidate of a chunk's blocks:
        ``min(chunk * S + 2 * reach, PW)``. The strip tile is ``per_lane - 1``
        columns wider, so a task's window may run past its last candidate.
    threads : int
        CUDA block size (1 for a launch of one lane per thread block).
    rank_bits : int
        Bits of the rank in a key: the bit length of ``2 * reach``.
    wide_key : bool
        True when keys need int64.
    confidence : bool
        Also find each block's runner-up (step 4b): every candidate's key is
        kept in shared memory for a second reduction.
    """

    chunk: int
    lanes: int
    per_lane: int
    strip_width: int
    threads: int
    rank_bits: int
    wide_key: bool
    confidence: bool = False

    @property
    def tasks(self) -> int:
        """Tasks per thread block."""
        return self.chunk * self.lanes

    @property
    def key_bytes(self) -> int:
        return 8 if self.wide_key else 4


def key_format(block_size: int, reach: int) -> tuple[int, bool]:
    """``(rank_bits, wide_key)`` for S = ``block_size`` and offsets up to ``reach``.

    Ranks run up to ``2 * reach``; SADs up to ``255 * S * S``. int32 keys are
    used while the largest key plus one (the "no candidate" key is the dtype's
    maximum) fits int32.
    """
    rank_bits = (2 * reach).bit_length()
    largest = ((PIXEL_MAX * block_size * block_size + 1) << rank_bits) - 1
    if largest >= INT64_MAX:
        raise ValueError(f"block_size {block_size} and reach {reach} give search keys beyond 64 bits")
    return rank_bits, largest >= INT32_MAX


def shared_bytes(block_size: int, chunk: int, lanes: int, per_lane: int, strip_width: int, key_bytes: int,
                 confidence: bool = False) -> int:
    """Shared memory of one thread block: the two uint8 tiles, the key tile, the reduction's buffers.

    With ``confidence`` the key tile holds every candidate position's key, and the
    runner-up's int32 tile and reduction come on top.
    """
    current = block_size * chunk * block_size
    strip = block_size * (strip_width + per_lane - 1)
    keys = chunk * lanes * (per_lane if confidence else 1) * key_bytes
    # tile_reduce's per-block output and per-warp partials, and the copy tile_extract reads.
    reduction = 2 * chunk * key_bytes + (MAX_THREADS // WARP_SIZE) * key_bytes
    if confidence:
        reduction += chunk * lanes * 4 + 2 * chunk * 4 + (MAX_THREADS // WARP_SIZE) * 4
    return current + strip + keys + reduction


def _round_up(value: int, multiple: int) -> int:
    return -(-value // multiple) * multiple


def candidate_layout(block_size: int, reach: int, proc_w: int, grid_w: int, *, cooperative: bool,
                     rows: int = 1, multiprocessors: int = 1, per_lane: int | None = None,
                     max_threads: int | None = None, confidence: bool = False) -> CandidateLayout | None:
    """Choose a :class:`CandidateLayout`, or ``None`` if even one block's tiles exceed :data:`SHARED_BUDGET`.

    Parameters
    ----------
    block_size, reach, proc_w, grid_w : int
        S, min(R, PW - S), the processed width and the grid width.
    cooperative : bool
        True where a thread block runs ``threads`` lanes (CUDA); False for one
        lane per thread block (Warp's CPU launches).
    rows, multiprocessors : int
        Block rows of a launch (batch * grid_h) and the device's
        multiprocessors, for the choice of ``chunk`` with lanes.
    per_lane, max_threads : int, optional
        :data:`PER_LANE` and :data:`MAX_THREADS` (as they are at the call) when omitted.
    confidence : bool
        A layout for a confidence stream (its tiles are larger; see :func:`shared_bytes`).

    With lanes, ``chunk`` minimises the lanes the busiest multiprocessor
    runs, ``ceil(rows * ceil(grid_w / chunk) / multiprocessors)`` thread
    blocks of ``threads`` lanes each, assuming thread blocks are spread evenly:
    that counts both the lanes a thread block leaves idle and an uneven last
    wave (a frame's search is about one wave on a large GPU). Ties go to the
    smaller thread block. With one lane, ``chunk`` is the largest that fits, up
    to :data:`MAX_CHUNK`, to save per-thread-block work.
    """
    per_lane = PER_LANE if per_lane is None else per_lane
    max_threads = MAX_THREADS if max_threads is None else max_threads
    candidates = 2 * reach + 1
    per_lane = max(1, min(per_lane, candidates))
    lanes = -(-candidates // per_lane)
    rank_bits, wide_key = key_format(block_size, reach)
    key_bytes = 8 if wide_key else 4

    def strip_if_fits(chunk: int) -> int | None:
        strip = min(chunk * block_size + 2 * reach, proc_w)
        if shared_bytes(block_size, chunk, lanes, per_lane, strip, key_bytes, confidence) > SHARED_BUDGET:
            return None
        return strip

    most = min(MAX_CHUNK, grid_w)
    if not cooperative:
        for chunk in range(most, 0, -1):
            strip = strip_if_fits(chunk)
            if strip is not None:
                return CandidateLayout(chunk, lanes, per_lane, strip, 1, rank_bits, wide_key, confidence)
        return None

    best = None
    for chunk in range(1, most + 1):
        tasks = chunk * lanes
        if chunk > 1 and tasks > max_threads:
            break
        strip = strip_if_fits(chunk)
        if strip is None:
            break
        threads = min(_round_up(tasks, WARP_SIZE), _round_up(max_threads, WARP_SIZE))
        thread_blocks = rows * -(-grid_w // chunk)
        busiest = -(-thread_blocks // multiprocessors) * _round_up(tasks, threads)
        if best is None or busiest < best[0]:
            best = (busiest, CandidateLayout(chunk, lanes, per_lane, strip, threads, rank_bits, wide_key, confidence))
    return None if best is None else best[1]


@lru_cache(maxsize=None)
def match_candidates_kernel(block_size: int, layout: CandidateLayout):
    """The search kernel for S = ``block_size`` and ``layout``.

    Launch with ``wp.launch_tiled(kernel, dim=(batch, grid_h, ceil(grid_w / layout.chunk)),
    block_dim=layout.threads, ...)``, the module loaded with that block_dim.
    """
    S = block_size
    CHUNK = layout.chunk
    LANES = layout.lanes
    PER = layout.per_lane
    CUR_W = layout.chunk * block_size
    STRIP_W = layout.strip_width
    STRIP_TILE_W = layout.strip_width + layout.per_lane - 1
    KEY = wp.int64 if layout.wide_key else wp.int32
    KEY_NONE = wp.constant(KEY(INT64_MAX if layout.wide_key else INT32_MAX))  # no candidate: above every key
    RANK_BITS = wp.constant(KEY(layout.rank_bits))
    RANK_MASK = wp.constant(KEY((1 << layout.rank_bits) - 1))
    Sums = wp.types.vector(length=PER, dtype=wp.int32)
    INT32_MAX_CONSTANT = wp.constant(INT32_MAX)  # the runner-up when there is none (NO_RUNNER_UP)
    CONFIDENCE = layout.confidence
    # The key tile's columns per block: a task's best key, or (confidence) every position's.
    KEY_COLUMNS = LANES * PER if CONFIDENCE else LANES
    Keys = wp.types.vector(length=PER, dtype=KEY)

    @wp.kernel(enable_backward=False, module="unique")
    def match_candidates(
        prev: wp.array3d(dtype=wp.uint8),
        cur: wp.array3d(dtype=wp.uint8),
        maps: wp.array4d(dtype=wp.int32),
        block_size: int,
        reach: int,
        proc_w: int,
        grid_w: int,
    ):
        """prev, cur : (batch, PH, PW) uint8; maps : (batch, 4 or 7, grid_h, grid_w) int32 (planes 0,
        1 and, for a confidence layout, 4 written).

        ``block_size`` repeats S as a run-time value: loops over it are then
        not unrolled, which would make compiling very slow; the loops over a
        task's ``per_lane`` candidates are unrolled, so its window and sums
        stay in registers.
        """
        b, gy, part, lane = wp.tid()
        y0 = gy * S
        c0 = part * CHUNK
        # Clamped so the strip starts inside the frame; every candidate of the
        # chunk's blocks still lies in its first STRIP_W columns (see
        # candidate_layout), and the window's overrun past the frame's right
        # edge reads zeros (tile_load's bounds check).
        strip_x = wp.clamp(c0 * S - reach, 0, proc_w - STRIP_W)
        cur_tile = wp.tile_load(cur, shape=(1, S, CUR_W), offset=(b, y0, c0 * S), storage="shared")
        prev_tile = wp.tile_load(prev, shape=(1, S, STRIP_TILE_W), offset=(b, y0, strip_x), storage="shared")
        # Every element is written below (the tasks cover the tile).
        keys = wp.tile_zeros(shape=(CHUNK, KEY_COLUMNS), dtype=KEY, storage="shared")
        threads = wp.block_dim()
        tasks = CHUNK * LANES
        # A uniform trip count: every lane reaches each cooperative scatter.
        for step in range((tasks + threads - 1) // threads):
            task = step * threads + lane
            i = task // LANES
            k = task - i * LANES
            gx = c0 + i
            key = KEY_NONE
            if wp.static(CONFIDENCE):
                position_keys = Keys(KEY_NONE)
            if task < tasks and gx < grid_w:
                x0 = gx * S
                # The block's candidate positions inside the frame: lo .. hi.
                lo = wp.max(x0 - reach, 0)
                hi = wp.min(x0 + reach, proc_w - block_size)
                p0 = lo + k * PER
                if p0 <= hi:
                    # The task's first candidate column in prev_tile, and the block's in
                    # cur_tile. Both are >= 0; wp.max says so to the compiler, which then
                    # drops the negative-index wrap-around of each tile read.
                    sx = wp.max(p0 - strip_x, 0)
                    cx = wp.max(i * S, 0)
                    sums = Sums()
                    for dy in range(block_size):
                        # window[c] holds prev_tile[dy, sx + dx + c] at step dx.
                        window = Sums()
                        for c in range(PER - 1):
                            window[c + 1] = int(prev_tile[0, dy, sx + c])
                        for dx in range(block_size):
                            for c in range(PER - 1):
                                window[c] = window[c + 1]
                            window[PER - 1] = int(prev_tile[0, dy, sx + dx + PER - 1])
                            value = int(cur_tile[0, dy, cx + dx])
                            for c in range(PER):
                                sums[c] = sums[c] + wp.abs(value - window[c])
                    for c in range(PER):
                        if p0 + c <= hi:
                            motion = x0 - p0 - c  # motion = -d for the candidate at x0 + d
                            rank = 2 * wp.abs(motion) - wp.where(motion < 0, 1, 0)
                            if wp.static(CONFIDENCE):
                                position_keys[c] = (KEY(sums[c]) << RANK_BITS) | KEY(rank)
                            else:
                                key = wp.min(key, (KEY(sums[c]) << RANK_BITS) | KEY(rank))
            if wp.static(CONFIDENCE):
                for c in range(PER):
                    wp.tile_scatter_masked(keys, i, k * PER + c, position_keys[c], task < tasks)
            else:
                wp.tile_scatter_masked(keys, i, k, key, task < tasks)
        winners = wp.tile_reduce(wp.min, keys, axis=1)
        if wp.static(CONFIDENCE):
            # Step 4b: each task's least SAD more than one pixel from its block's winner, then
            # their minimum per block. Every element is written (the tasks cover the tile).
            far_sads = wp.tile_zeros(shape=(CHUNK, LANES), dtype=wp.int32, storage="shared")
            for step in range((tasks + threads - 1) // threads):
                task = step * threads + lane
                i = task // LANES
                k = task - i * LANES
                # Every lane extracts (a uniform count of cooperative calls).
                winner_rank = int(winners[wp.min(i, CHUNK - 1)] & RANK_MASK)
                winner_motion = wp.where(winner_rank % 2 == 1, -((winner_rank + 1) // 2), (winner_rank + 1) // 2)
                far = INT32_MAX_CONSTANT
                if task < tasks:
                    for c in range(PER):
                        key = keys[i, k * PER + c]
                        if key != KEY_NONE:
                            rank = int(key & RANK_MASK)
                            motion = wp.where(rank % 2 == 1, -((rank + 1) // 2), (rank + 1) // 2)
                            if wp.abs(motion - winner_motion) > 1:
                                far = wp.min(far, int(key >> RANK_BITS))
                wp.tile_scatter_masked(far_sads, i, k, far, task < tasks)
            seconds = wp.tile_reduce(wp.min, far_sads, axis=1)
        for step in range((CHUNK + threads - 1) // threads):
            i = step * threads + lane
            # Every lane extracts (a uniform count of cooperative calls); only lanes of a block write.
            key = winners[wp.min(i, CHUNK - 1)]
            if wp.static(CONFIDENCE):
                second = seconds[wp.min(i, CHUNK - 1)]
            gx = c0 + i
            if i < CHUNK and gx < grid_w:
                rank = int(key & RANK_MASK)
                magnitude = (rank + 1) // 2
                maps[b, 0, gy, gx] = wp.where(rank % 2 == 1, -magnitude, magnitude)
                maps[b, 1, gy, gx] = int(key >> RANK_BITS)
                if wp.static(CONFIDENCE):
                    maps[b, 4, gy, gx] = second

    return match_candidates
