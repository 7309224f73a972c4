/* Step 4 with exact pruning (successive elimination, as in x264's exhaustive search).
 *
 * For any candidate, SAD >= |sum(block) - sum(candidate)|. A candidate is visited only while
 * that bound can still beat the best so far in (SAD, rank) order; its SAD is summed row by row
 * and abandoned as soon as the partial sum cannot win either. Both tests only skip candidates
 * that cannot be chosen, so the result is the exhaustive search's.
 *
 * Block and candidate sums come from strip_sums, computed once per frame: per block row, the
 * prefix sums over x of the column sums of its BLOCK_SIZE rows.
 *
 * A confidence stream (CONFIDENCE) keeps the four smallest keys (SAD, rank) instead of the best
 * alone (see opencl_naive.cl), and both tests are made against the fourth of them: a candidate
 * is skipped, or its SAD abandoned, only once it cannot be among the four best, so the four
 * are those of the exhaustive search and so are the winner and the runner-up.
 */

#define SUMS_W (PROC_W + 1)

/* Per block row by: sums[x] = sum of the pixels of rows by*S .. by*S + S - 1, columns 0 .. x-1.
 * Unsigned arithmetic wraps, but every difference of two entries the search takes is a window
 * sum below 2**31, which the wrapped difference gives exactly.
 * NDRange: (GRID_H, batch). */
__kernel void strip_sums(__global const uchar *restrict frame, __global uint *restrict sums)
{
    const int by = get_global_id(0), b = get_global_id(1);
    if (by >= GRID_H)
        return;
    __global const uchar *rows = frame + b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD;
    __global uint *out = sums + ((size_t)b * GRID_H + by) * SUMS_W;
    uint running = 0;
    out[0] = 0;
    for (int x = 0; x < PROC_W; ++x) {
        uint column = 0;
        for (int r = 0; r < BLOCK_SIZE; ++r)
            column += rows[r * PITCH + x];
        running += column;
        out[x + 1] = running;
    }
}

/* SAD of the block at block_pixels against the candidate at candidate_pixels, or a partial sum
 * that already shows it cannot beat (best_sad, best_rank) with its rank. */
uint pruned_sad(__global const uchar *block_pixels, __global const uchar *candidate_pixels,
                       uint rank, uint best_sad, uint best_rank)
{
    uint sad = 0;
    for (int r = 0; r < BLOCK_SIZE; ++r) {
        for (int i = 0; i < BLOCK_SIZE; ++i)
            sad += pixel_difference(block_pixels[r * PITCH + i], candidate_pixels[r * PITCH + i]);
        if (sad > best_sad || (sad == best_sad && rank > best_rank))
            break;
    }
    return sad;
}

#ifdef CONFIDENCE
/* SAD of the block against the candidate of rank `rank`, or a partial sum whose key already
 * exceeds `limit` (the fourth best key so far): then the candidate cannot be among the four. */
uint pruned_sad_key(__global const uchar *block_pixels, __global const uchar *candidate_pixels,
                    uint rank, search_key limit)
{
    uint sad = 0;
    for (int r = 0; r < BLOCK_SIZE; ++r) {
        for (int i = 0; i < BLOCK_SIZE; ++i)
            sad += pixel_difference(block_pixels[r * PITCH + i], candidate_pixels[r * PITCH + i]);
        if (make_key(sad, rank) > limit)
            break;
    }
    return sad;
}
#endif

/* NDRange: (GRID_W rounded up, GRID_H rounded up, batch). The motion plane of `maps` still
 * holds the previous frame's motion field, whose value for this block is searched first as a
 * good guess. */
__kernel void match_pruned(__global const uchar *restrict prev, __global const uchar *restrict cur,
                           __global const uint *restrict prev_sums, __global const uint *restrict cur_sums,
                           __global int *restrict maps)
{
    const int bx = get_global_id(0), by = get_global_id(1), b = get_global_id(2);
    if (bx >= GRID_W || by >= GRID_H)
        return;
    const int x0 = bx * BLOCK_SIZE;
    const size_t row0 = b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD;
    const size_t sums_row = ((size_t)b * GRID_H + by) * SUMS_W;
    __global const uchar *block = cur + row0 + x0;
    __global const uint *prev_row_sums = prev_sums + sums_row;
    const uint block_sum = cur_sums[sums_row + x0 + BLOCK_SIZE] - cur_sums[sums_row + x0];
    const int i = by * GRID_W + bx;

    int guess = maps[MAP_AT(b, PLANE_MOTION, i)];
    if (guess < -SEARCH_EXTENT || guess > SEARCH_EXTENT || !offset_fits(x0, -guess))
        guess = 0;
#ifdef CONFIDENCE
    search_key top[4] = {KEY_NONE, KEY_NONE, KEY_NONE, KEY_NONE};
    keep_four(top, make_key(pruned_sad_key(block, prev + row0 + x0 - guess, motion_rank(guess), KEY_NONE),
                            motion_rank(guess)));
    for (int rank = 0; rank < CANDIDATES; ++rank) {
        const int m = motion_of_rank(rank), d = -m;
        if (m == guess || !offset_fits(x0, d))
            continue;
        const uint bound = pixel_difference(block_sum, prev_row_sums[x0 + d + BLOCK_SIZE] - prev_row_sums[x0 + d]);
        if (make_key(bound, rank) > top[3])
            continue;
        /* An abandoned partial sum's key exceeds top[3]: inserting it changes nothing. */
        keep_four(top, make_key(pruned_sad_key(block, prev + row0 + x0 + d, rank, top[3]), rank));
    }
    store_four(maps, b, i, top);
#else
    uint best_rank = motion_rank(guess);
    uint best_sad = pruned_sad(block, prev + row0 + x0 - guess, best_rank, UINT_MAX, UINT_MAX);

    for (int rank = 0; rank < CANDIDATES; ++rank) {
        const int m = motion_of_rank(rank), d = -m;
        if (m == guess || !offset_fits(x0, d))
            continue;
        const uint bound = pixel_difference(block_sum, prev_row_sums[x0 + d + BLOCK_SIZE] - prev_row_sums[x0 + d]);
        if (bound > best_sad || (bound == best_sad && (uint)rank > best_rank))
            continue;
        const uint sad = pruned_sad(block, prev + row0 + x0 + d, rank, best_sad, best_rank);
        if (sad < best_sad || (sad == best_sad && (uint)rank < best_rank)) {
            best_sad = sad;
            best_rank = rank;
        }
    }
    maps[MAP_AT(b, PLANE_MOTION, i)] = motion_of_rank((int)best_rank);
    maps[MAP_AT(b, PLANE_COST, i)] = (int)best_sad;
#endif
}
