/* Step 4, the straightforward way: one work-item per (stream, block) searches every
 * candidate in tie-break order straight from global memory.
 *
 * A confidence stream (CONFIDENCE) keeps the four smallest keys (SAD, rank) of the block's
 * candidates instead of the best alone; the winner is the first, the runner-up of step 4b the
 * first of the others more than one pixel from it (runner_up_of_four()). Every candidate is
 * inserted, so the four are exact.
 * NDRange: (GRID_W rounded up, GRID_H rounded up, batch). */
__kernel void match_naive(__global const uchar *restrict prev, __global const uchar *restrict cur,
                          __global int *restrict maps)
{
    const int bx = get_global_id(0), by = get_global_id(1), b = get_global_id(2);
    if (bx >= GRID_W || by >= GRID_H)
        return;
    const int x0 = bx * BLOCK_SIZE;
    const size_t row0 = b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD;
    __global const uchar *block = cur + row0 + x0;
#ifdef CONFIDENCE
    search_key top[4] = {KEY_NONE, KEY_NONE, KEY_NONE, KEY_NONE};
#else
    int best_cost = INT_MAX, best_motion = 0;
#endif
    /* Candidates in increasing rank, keeping strict improvements: the lowest rank wins ties. */
    for (int rank = 0; rank < CANDIDATES; ++rank) {
        const int m = motion_of_rank(rank);
        if (!offset_fits(x0, -m))
            continue;
        __global const uchar *candidate = prev + row0 + x0 - m;
        int sad = 0;
        for (int r = 0; r < BLOCK_SIZE; ++r)
            for (int i = 0; i < BLOCK_SIZE; ++i)
                sad += pixel_difference(block[r * PITCH + i], candidate[r * PITCH + i]);
#ifdef CONFIDENCE
        keep_four(top, make_key(sad, rank));
#else
        if (sad < best_cost) {
            best_cost = sad;
            best_motion = m;
        }
#endif
    }
    const int i = by * GRID_W + bx;
#ifdef CONFIDENCE
    store_four(maps, b, i, top);
#else
    maps[MAP_AT(b, PLANE_MOTION, i)] = best_motion;
    maps[MAP_AT(b, PLANE_COST, i)] = best_cost;
#endif
}
