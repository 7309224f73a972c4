/* Step 4 with local memory: one work-group per tile of TILE_BLOCKS blocks of one block row.
 *
 * The group stages the tile's rows of the current frame and the previous frame's search strip
 * (the same rows, the tile's columns widened by SEARCH_EXTENT on both sides) in local memory,
 * CHUNK_ROWS rows at a time; then LANES work-items per block each sum the SADs of every
 * LANES-th candidate from local memory, and a tree over the lanes picks the winner in
 * (SAD, rank) order. Strip columns outside the frame are staged as 0: the candidates that
 * would read them do not fit and are never chosen.
 *
 * A confidence stream (CONFIDENCE) then runs a second reduction over the same lanes: each lane
 * takes the least SAD of its candidates (still in partial[]) more than one pixel from the
 * winner, and a tree of minima over the lanes gives the block's runner-up (step 4b). The
 * minimum of exact SADs does not depend on the order, so it is the reference's.
 *
 * Extra defines:
 *   TILE_BLOCKS  blocks per work-group
 *   LANES        work-items per block, a power of two
 *   PER_LANE     candidates per work-item, ceil(CANDIDATES / LANES)
 *   CHUNK_ROWS   rows staged at once (BLOCK_SIZE when they fit the local memory)
 * NDRange: (ceil(GRID_W / TILE_BLOCKS) * TILE_BLOCKS * LANES, GRID_H, batch),
 * local (TILE_BLOCKS * LANES, 1, 1).
 */

#define GROUP (TILE_BLOCKS * LANES)
#define TILE_W (TILE_BLOCKS * BLOCK_SIZE)
#define STRIP_W (TILE_W + 2 * SEARCH_EXTENT)

__kernel __attribute__((reqd_work_group_size(GROUP, 1, 1)))
void match_tiled(__global const uchar *restrict prev, __global const uchar *restrict cur,
                 __global int *restrict maps)
{
    __local uchar tile[CHUNK_ROWS * TILE_W];
    __local uchar strip[CHUNK_ROWS * STRIP_W];
    __local uint lane_sad[GROUP];
    __local uint lane_rank[GROUP];

    const int lid = get_local_id(0);
    const int block = lid / LANES, lane = lid % LANES;
    const int by = get_global_id(1), b = get_global_id(2);
    const int tile_x0 = get_group_id(0) * TILE_W;
    const int strip_x0 = tile_x0 - SEARCH_EXTENT;
    const int bx = get_group_id(0) * TILE_BLOCKS + block;
    const int x0 = bx * BLOCK_SIZE;
    const size_t row0 = b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD;

    uint partial[PER_LANE];
    for (int k = 0; k < PER_LANE; ++k)
        partial[k] = 0;

    for (int r0 = 0; r0 < BLOCK_SIZE; r0 += CHUNK_ROWS) {
        const int rows = BLOCK_SIZE - r0 < CHUNK_ROWS ? BLOCK_SIZE - r0 : CHUNK_ROWS;
        barrier(CLK_LOCAL_MEM_FENCE);  /* the previous chunk is no longer read */
        for (int idx = lid; idx < rows * TILE_W; idx += GROUP) {
            const int r = idx / TILE_W, x = tile_x0 + idx % TILE_W;
            tile[idx] = x < PROC_W ? cur[row0 + (size_t)(r0 + r) * PITCH + x] : 0;
        }
        for (int idx = lid; idx < rows * STRIP_W; idx += GROUP) {
            const int r = idx / STRIP_W, x = strip_x0 + idx % STRIP_W;
            strip[idx] = (x >= 0 && x < PROC_W) ? prev[row0 + (size_t)(r0 + r) * PITCH + x] : 0;
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        if (bx < GRID_W) {
            for (int k = 0; k < PER_LANE; ++k) {
                const int j = lane + k * LANES;  /* candidate offset d = j - SEARCH_EXTENT */
                if (j >= CANDIDATES)
                    break;
                uint sad = 0;
                for (int r = 0; r < rows; ++r) {
                    __local const uchar *pixels = tile + r * TILE_W + block * BLOCK_SIZE;
                    __local const uchar *candidate = strip + r * STRIP_W + block * BLOCK_SIZE + j;
                    for (int i = 0; i < BLOCK_SIZE; ++i)
                        sad += pixel_difference(pixels[i], candidate[i]);
                }
                partial[k] += sad;
            }
        }
    }

    uint best_sad = UINT_MAX, best_rank = UINT_MAX;
    for (int k = 0; k < PER_LANE; ++k) {
        const int j = lane + k * LANES;
        const int d = j - SEARCH_EXTENT;
        if (j < CANDIDATES && offset_fits(x0, d)) {
            const uint rank = motion_rank(-d);
            if (partial[k] < best_sad || (partial[k] == best_sad && rank < best_rank)) {
                best_sad = partial[k];
                best_rank = rank;
            }
        }
    }
    lane_sad[lid] = best_sad;
    lane_rank[lid] = best_rank;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int step = LANES / 2; step > 0; step >>= 1) {
        if (lane < step) {
            const uint s = lane_sad[lid + step], q = lane_rank[lid + step];
            if (s < lane_sad[lid] || (s == lane_sad[lid] && q < lane_rank[lid])) {
                lane_sad[lid] = s;
                lane_rank[lid] = q;
            }
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
#ifdef CONFIDENCE
    /* Every lane reads its block's winner before lane_sad is reused for the runner-up. */
    const uint winner_sad = lane_sad[block * LANES];
    const int winner_motion = motion_of_rank((int)lane_rank[block * LANES]);
    uint far = UINT_MAX;
    for (int k = 0; k < PER_LANE; ++k) {
        const int j = lane + k * LANES;
        const int d = j - SEARCH_EXTENT;
        if (j < CANDIDATES && offset_fits(x0, d) && abs(-d - winner_motion) > 1)
            far = min(far, partial[k]);
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    lane_sad[lid] = far;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int step = LANES / 2; step > 0; step >>= 1) {
        if (lane < step)
            lane_sad[lid] = min(lane_sad[lid], lane_sad[lid + step]);
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lane == 0 && bx < GRID_W) {
        const int i = by * GRID_W + bx;
        maps[MAP_AT(b, PLANE_MOTION, i)] = winner_motion;
        maps[MAP_AT(b, PLANE_COST, i)] = (int)winner_sad;
        maps[MAP_AT(b, PLANE_SECOND, i)] = lane_sad[lid] == UINT_MAX ? NO_RUNNER_UP : (int)lane_sad[lid];
    }
#else
    if (lane == 0 && bx < GRID_W) {
        const int i = by * GRID_W + bx;
        maps[MAP_AT(b, PLANE_MOTION, i)] = motion_of_rank((int)lane_rank[lid]);
        maps[MAP_AT(b, PLANE_COST, i)] = (int)lane_sad[lid];
    }
#endif
}
