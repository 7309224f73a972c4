/* Step 4 shaped for CPU devices (PoCL): SIMD across candidates.
 *
 * Lane j of vector k holds candidate offset d = 16 k + j - SEARCH_EXTENT. For each pixel of
 * the block, one broadcast of the current pixel against one unaligned 16-byte load of the
 * previous row per vector gives 16 absolute differences, added into 16 per-candidate sums:
 * no horizontal reduction until the end, any block size, loads that walk along the rows.
 * The previous frame is padded by SEARCH_EXTENT columns on the left and enough on the right
 * that every load stays inside the buffer; candidates that do not fit the frame are masked
 * at selection time.
 *
 * Extra defines:
 *   CHUNK   candidate vectors summed per pass over the block (kept in registers)
 *   CHUNKS  passes; CHUNK * CHUNKS * 16 >= CANDIDATES
 *   BLOCKS_PER_ITEM  horizontally adjacent blocks one work-item searches
 *   ROW_CANDIDATES  candidates after the 16 * CHUNK * CHUNKS of the vectors, searched one at a
 *           time with the block's rows as vectors (BLOCK_SIZE 8 or 16 only): S vector steps per
 *           candidate instead of S * S per 16, for the few that would leave a vector mostly
 *           empty (the last of the 2R + 1 = 16 k + 1 candidates of R = 8 k)
 * NDRange of match_cpu: (ceil(GRID_W / BLOCKS_PER_ITEM) rounded up, GRID_H, batch).
 *
 * A registering stream (VERTICAL_RANGE > 0, docs/ALGORITHM.md step 3b) reads row y of the
 * previous frame at clamp(y + dy, 0, ROWS - 1), dy from opencl_register.cl's vertical_shift:
 * the rows of its registered copy, without the copy.
 *
 * A confidence stream (CONFIDENCE) keeps packed keys (SAD, rank) instead (see
 * opencl_common.cl): per lane the two smallest of the lane's candidates, in uint8 (ulong8 for
 * WIDE_KEYS) vectors, and for the candidates searched by rows a scalar top four. Lane l holds
 * candidates j = l, l + 8, l + 16, ...; three consecutive candidates never share a lane, so the
 * best candidate more than one pixel from the winner (the runner-up of step 4b) has at most one
 * better candidate in its lane (the one of the winner and its two neighbours that shares it) and
 * is among that lane's two, or, searched by rows, among the four there (at most three are
 * better). The winner is the least key of all; the runner-up the least SAD, among all the keys
 * kept, of those more than one pixel from it: exactly the reference's.
 */

/* Vectors are at most 256 bits wide: with AVX2, PoCL passes wider ones to its built-ins badly. */
#if BLOCK_SIZE <= 16
/* 255 * 16 * 16 = 65280: a SAD of a block of up to 16 x 16 fits 16 bits, 16 lanes per register. */
#define WIDE_SUMS 0
#else
#define WIDE_SUMS 1
#endif

/* |a - b| per lane as max - min with plain operators: PoCL calls its abs_diff() out of line,
 * while this compiles to three byte instructions. */
uchar16 abs_difference(uchar16 a, uchar16 b) { return (a > b ? a : b) - (a > b ? b : a); }

#if ROW_CANDIDATES
/* Each lane of the row sums holds at most S * 255, and their total fits 16 bits. */
#if BLOCK_SIZE == 8
typedef uchar8 block_row;
typedef ushort8 block_row_sums;
#define LOAD_ROW(p) LOAD8(0, p)
#define CONVERT_ROW_SUMS convert_ushort8
#define row_total total_of_lanes8
#elif BLOCK_SIZE == 16
typedef uchar16 block_row;
typedef ushort16 block_row_sums;
#define LOAD_ROW(p) LOAD16(0, p)
#define CONVERT_ROW_SUMS convert_ushort16
#define row_total total_of_lanes16
#else
#error "ROW_CANDIDATES needs BLOCK_SIZE 8 or 16"
#endif
#define ROW_FIRST (16 * CHUNK * CHUNKS)
#if ROW_FIRST + ROW_CANDIDATES != CANDIDATES
#error "the vectors and ROW_CANDIDATES must cover the candidates exactly"
#endif
#endif

/* Lane by lane, keep candidate j = first_j + lane (its SAD in sad) where it fits in the frame and
 * beats the best so far in (SAD, rank) order. */
void keep_better(uint8 sad, int first_j, int first_fit, int last_fit, uint8 *best_sad, uint8 *best_rank)
{
    const int8 j = (int8)(first_j) + (int8)(0, 1, 2, 3, 4, 5, 6, 7);
    const int8 m = (int8)(SEARCH_EXTENT) - j; /* motion = -d */
    const uint8 rank = as_uint8(m >= 0 ? 2 * m : -2 * m - 1);
    const int8 wins = (j >= first_fit) & (j <= last_fit)
                      & ((sad < *best_sad) | ((sad == *best_sad) & (rank < *best_rank)));
    *best_sad = wins ? sad : *best_sad;
    *best_rank = wins ? rank : *best_rank;
}

#ifdef CONFIDENCE
/* Eight packed keys (opencl_common.cl), one per lane, and the lane masks that select among them. */
#if WIDE_KEYS
typedef ulong8 search_keys8;
typedef ulong4 search_key4;
typedef ulong2 search_key2;
#define CONVERT_KEYS8 convert_ulong8
#define KEY_LANES8(mask) convert_long8(mask)
#else
typedef uint8 search_keys8;
typedef uint4 search_key4;
typedef uint2 search_key2;
#define CONVERT_KEYS8 convert_uint8
#define KEY_LANES8(mask) (mask)
#endif

/* Lane by lane, keep the two smallest keys of the lane's candidates: candidate j = first_j + lane
 * (its SAD in sad) enters where it fits in the frame; first < second per lane. */
void keep_two(uint8 sad, int first_j, int first_fit, int last_fit, search_keys8 *first, search_keys8 *second)
{
    const int8 j = (int8)(first_j) + (int8)(0, 1, 2, 3, 4, 5, 6, 7);
    const int8 m = (int8)(SEARCH_EXTENT) - j; /* motion = -d */
    const uint8 rank = as_uint8(m >= 0 ? 2 * m : -2 * m - 1);
    const int8 fits = (j >= first_fit) & (j <= last_fit);
    const search_keys8 key = select((search_keys8)(KEY_NONE), (CONVERT_KEYS8(sad) << RANK_BITS) | CONVERT_KEYS8(rank),
                                    KEY_LANES8(fits));
    *second = min(*second, max(*first, key));
    *first = min(*first, key);
}

/* The least of eight keys. */
search_key least_key8(search_keys8 keys)
{
    const search_key4 four = min(keys.lo, keys.hi);
    const search_key2 two = min(four.lo, four.hi);
    return min(two.x, two.y);
}

/* Lane by lane, the SAD of each key unless its rank is one of the three given (the winner's and its
 * neighbours'), else UINT_MAX. "No candidate" keys give a SAD above every real one (at least
 * KEY_NONE >> RANK_BITS, or UINT_MAX), never a neighbour's rank. */
uint8 far_sads8(search_keys8 keys, uint rank_a, uint rank_b, uint rank_c)
{
    const uint8 rank = convert_uint8(keys & (search_keys8)(RANK_MASK));
    const int8 far = as_int8(rank != (uint8)(rank_a)) & as_int8(rank != (uint8)(rank_b)) & as_int8(rank != (uint8)(rank_c));
    return select((uint8)(UINT_MAX), convert_uint8_sat(keys >> RANK_BITS), far);
}

/* The least SAD more than one pixel from the winner among both keys of every lane; at least
 * NO_SAD when there is none. */
#define NO_SAD ((uint)min((search_key)UINT_MAX, KEY_NONE >> RANK_BITS))
uint least_far_sad(search_keys8 first, search_keys8 second, int winner_motion)
{
    const uint rank_a = motion_rank(winner_motion), rank_b = motion_rank(winner_motion - 1);
    const uint rank_c = motion_rank(winner_motion + 1);
    const uint8 sad = min(far_sads8(first, rank_a, rank_b, rank_c), far_sads8(second, rank_a, rank_b, rank_c));
    const uint4 four = min(sad.lo, sad.hi);
    const uint2 two = min(four.lo, four.hi);
    return min(two.x, two.y);
}
#endif

#if defined(VERTICAL_RANGE) && VERTICAL_RANGE > 0
/* Row r of the block row's window in the previous frame, dy rows down, the edge rows repeated. */
#define PREV_ROW(r) (window + (ptrdiff_t)(clamp(y0 + (r) + dy, 0, ROWS - 1) - y0) * PITCH)
#else
#define PREV_ROW(r) (window + (r) * PITCH)
#endif

/* Search blocks bx_first .. bx_end - 1 of block row by of stream b, in the previous frame moved by
 * dy rows (0 unless the stream registers). */
void search_blocks(__global const uchar *restrict prev, __global const uchar *restrict cur,
                   __global int *restrict maps, int bx_first, int bx_end, int by, int b, int dy)
{
    const size_t row0 = b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD;
#if defined(VERTICAL_RANGE) && VERTICAL_RANGE > 0
    const int y0 = by * BLOCK_SIZE;
#endif

    for (int bx = bx_first; bx < bx_end; ++bx) {
        const int x0 = bx * BLOCK_SIZE;
        __global const uchar *block = cur + row0 + x0;
        __global const uchar *window = prev + row0 + x0 - SEARCH_EXTENT;
        /* Candidate j fits when 0 <= x0 + d and x0 + d + S <= PROC_W, d = j - SEARCH_EXTENT. */
        const int first_fit = x0 < SEARCH_EXTENT ? SEARCH_EXTENT - x0 : 0;
        const int last_fit = PROC_W - BLOCK_SIZE - x0 < SEARCH_EXTENT ? PROC_W - BLOCK_SIZE - x0 + SEARCH_EXTENT
                                                                      : CANDIDATES - 1;
#ifdef CONFIDENCE
        search_keys8 first_keys = (search_keys8)(KEY_NONE), second_keys = (search_keys8)(KEY_NONE);
#define KEEP(sad8, first_j) keep_two(sad8, first_j, first_fit, last_fit, &first_keys, &second_keys)
#else
        uint8 best_sad = (uint8)(UINT_MAX), best_rank = (uint8)(UINT_MAX);
#define KEEP(sad8, first_j) keep_better(sad8, first_j, first_fit, last_fit, &best_sad, &best_rank)
#endif
        for (int c = 0; c < CHUNKS; ++c) {
#if WIDE_SUMS
            uint8 sums_lo[CHUNK], sums_hi[CHUNK];
#else
            ushort16 sums[CHUNK];
#endif
#pragma unroll
            for (int k = 0; k < CHUNK; ++k) {
#if WIDE_SUMS
                sums_lo[k] = sums_hi[k] = (uint8)(0);
#else
                sums[k] = (ushort16)(0);
#endif
            }
            for (int r = 0; r < BLOCK_SIZE; ++r) {
                __global const uchar *pixels = block + r * PITCH;
                __global const uchar *row = PREV_ROW(r) + c * CHUNK * 16;
#pragma unroll
                for (int i = 0; i < BLOCK_SIZE; ++i) {
                    const uchar16 pixel = (uchar16)(pixels[i]);
#pragma unroll
                    for (int k = 0; k < CHUNK; ++k) {
                        const uchar16 diff = abs_difference(pixel, LOAD16(k, row + i));
#if WIDE_SUMS
                        sums_lo[k] += convert_uint8(diff.lo);
                        sums_hi[k] += convert_uint8(diff.hi);
#else
                        sums[k] += convert_ushort16(diff);
#endif
                    }
                }
            }
#pragma unroll
            for (int k = 0; k < CHUNK; ++k) {
                const int first_j = (c * CHUNK + k) * 16;
#if WIDE_SUMS
                KEEP(sums_lo[k], first_j);
                KEEP(sums_hi[k], first_j + 8);
#else
                KEEP(convert_uint8(sums[k].lo), first_j);
                KEEP(convert_uint8(sums[k].hi), first_j + 8);
#endif
            }
        }
#undef KEEP
        const int i = by * GRID_W + bx;
#ifdef CONFIDENCE
        search_key tail[4] = {KEY_NONE, KEY_NONE, KEY_NONE, KEY_NONE};
#else
        /* The best of the 8 lanes, in (SAD, rank) order. */
        const int4 w4 = (best_sad.hi < best_sad.lo) | ((best_sad.hi == best_sad.lo) & (best_rank.hi < best_rank.lo));
        const uint4 sad4 = w4 ? best_sad.hi : best_sad.lo, rank4 = w4 ? best_rank.hi : best_rank.lo;
        const int2 w2 = (sad4.hi < sad4.lo) | ((sad4.hi == sad4.lo) & (rank4.hi < rank4.lo));
        const uint2 sad2 = w2 ? sad4.hi : sad4.lo, rank2 = w2 ? rank4.hi : rank4.lo;
        const bool w1 = sad2.y < sad2.x || (sad2.y == sad2.x && rank2.y < rank2.x);
        uint sad = w1 ? sad2.y : sad2.x, rank = w1 ? rank2.y : rank2.x;
#endif
#if ROW_CANDIDATES
        for (int j = ROW_FIRST; j < CANDIDATES; ++j) {
            if (j < first_fit || j > last_fit)
                continue;
            block_row_sums sums = (block_row_sums)(0);
#pragma unroll
            for (int r = 0; r < BLOCK_SIZE; ++r) {
                const block_row a = LOAD_ROW(block + r * PITCH), c = LOAD_ROW(PREV_ROW(r) + j);
                sums += CONVERT_ROW_SUMS((a > c ? a : c) - (a > c ? c : a));
            }
            const uint candidate_sad = row_total(sums), candidate_rank = (uint)motion_rank(SEARCH_EXTENT - j);
#ifdef CONFIDENCE
            keep_four(tail, make_key(candidate_sad, candidate_rank));
#else
            if (candidate_sad < sad || (candidate_sad == sad && candidate_rank < rank)) {
                sad = candidate_sad;
                rank = candidate_rank;
            }
#endif
        }
#endif
#ifdef CONFIDENCE
        const search_key winner = min(least_key8(first_keys), tail[0]);
        const int winner_motion = key_motion(winner);
        uint second = least_far_sad(first_keys, second_keys, winner_motion);
        for (int k = 0; k < 4; ++k)
            if (tail[k] != KEY_NONE && abs(key_motion(tail[k]) - winner_motion) > 1)
                second = min(second, key_sad(tail[k]));
        maps[MAP_AT(b, PLANE_MOTION, i)] = winner_motion;
        maps[MAP_AT(b, PLANE_COST, i)] = (int)key_sad(winner);
        maps[MAP_AT(b, PLANE_SECOND, i)] = second >= NO_SAD ? NO_RUNNER_UP : (int)second;
#else
        maps[MAP_AT(b, PLANE_MOTION, i)] = motion_of_rank((int)rank);
        maps[MAP_AT(b, PLANE_COST, i)] = (int)sad;
#endif
    }
}

#if defined(VERTICAL_RANGE) && VERTICAL_RANGE > 0
#define SHIFT_ARGUMENT , __global const int *restrict shifts
#define SHIFT_OF(b) shifts[b]
#else
#define SHIFT_ARGUMENT
#define SHIFT_OF(b) 0
#endif

__kernel void match_cpu(__global const uchar *restrict prev, __global const uchar *restrict cur,
                        __global int *restrict maps SHIFT_ARGUMENT)
{
    const int bx_first = get_global_id(0) * BLOCKS_PER_ITEM, b = get_global_id(2);
    search_blocks(prev, cur, maps, bx_first, min(bx_first + BLOCKS_PER_ITEM, GRID_W), get_global_id(1), b,
                  SHIFT_OF(b));
}

/* Steps 1-4 in one launch (CPU devices): each work-item greys and downscales the BLOCK_SIZE
 * rows of its block row into cur, then searches the row's blocks (and, for a confidence
 * stream, takes their texture first). Every pixel of cur it reads it wrote itself, so
 * work-items need no synchronisation; one launch instead of two saves a wake-up of the
 * device's threads, and the rows are still in cache when they are searched.
 * NDRange: (GRID_H, batch). */
__kernel void frame_cpu(__global const uchar *restrict frames, __global const uchar *restrict prev,
                        __global uchar *restrict cur, __global int *restrict maps)
{
    const int by = get_global_id(0), b = get_global_id(1);
    if (by >= GRID_H)
        return;
    for (int r = 0; r < BLOCK_SIZE; ++r)
        preprocess_row(frames, cur, by * BLOCK_SIZE + r, b);
#ifdef CONFIDENCE
    texture_row(cur, maps, by, b);
#endif
    search_blocks(prev, cur, maps, 0, GRID_W, by, b, 0);
}

#if defined(VERTICAL_RANGE) && VERTICAL_RANGE > 0
/* Steps 1-2 and 4c with the row sums of step 3b in one launch (CPU devices): each work-item
 * greys and downscales the BLOCK_SIZE rows of its block row, takes their texture (confidence
 * streams) and their sums. A registering stream cannot search in the same launch: the shift
 * needs every row's sum first. NDRange: (GRID_H, batch). */
__kernel void frame_rows_cpu(__global const uchar *restrict frames, __global uchar *restrict cur,
                             __global int *restrict maps, __global int *restrict sums)
{
    const int by = get_global_id(0), b = get_global_id(1);
    if (by >= GRID_H)
        return;
    for (int r = 0; r < BLOCK_SIZE; ++r) {
        const int y = by * BLOCK_SIZE + r;
        preprocess_row(frames, cur, y, b);
        sums[b * ROWS + y] = row_sum(cur, y, b);
    }
#ifdef CONFIDENCE
    texture_row(cur, maps, by, b);
#endif
}
#endif
