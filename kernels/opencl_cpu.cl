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
#if BLOCK_SIZE == 8
typedef uchar8 block_row;
typedef ushort8 block_row_sums;
#define LOAD_ROW(p) LOAD8(0, p)
#define CONVERT_ROW_SUMS convert_ushort8
/* The total of the lanes; each lane holds at most 8 * 255, so the sums fit 16 bits. */
uint row_total(ushort8 sums)
{
    const ushort4 four = sums.lo + sums.hi;
    const ushort2 two = four.lo + four.hi;
    return (uint)two.x + two.y;
}
#elif BLOCK_SIZE == 16
typedef uchar16 block_row;
typedef ushort16 block_row_sums;
#define LOAD_ROW(p) LOAD16(0, p)
#define CONVERT_ROW_SUMS convert_ushort16
/* The total of the lanes; each lane holds at most 16 * 255, so the partial sums fit 16 bits. */
uint row_total(ushort16 sums)
{
    const ushort8 eight = sums.lo + sums.hi;
    const ushort4 four = eight.lo + eight.hi;
    const ushort2 two = four.lo + four.hi;
    return (uint)two.x + two.y;
}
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

/* Search blocks bx_first .. bx_end - 1 of block row by of stream b. */
void search_blocks(__global const uchar *restrict prev, __global const uchar *restrict cur,
                   __global int *restrict motion, __global int *restrict cost, int bx_first, int bx_end,
                   int by, int b)
{
    const size_t row0 = b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD;

    for (int bx = bx_first; bx < bx_end; ++bx) {
        const int x0 = bx * BLOCK_SIZE;
        __global const uchar *block = cur + row0 + x0;
        __global const uchar *window = prev + row0 + x0 - SEARCH_EXTENT;
        /* Candidate j fits when 0 <= x0 + d and x0 + d + S <= PROC_W, d = j - SEARCH_EXTENT. */
        const int first_fit = x0 < SEARCH_EXTENT ? SEARCH_EXTENT - x0 : 0;
        const int last_fit = PROC_W - BLOCK_SIZE - x0 < SEARCH_EXTENT ? PROC_W - BLOCK_SIZE - x0 + SEARCH_EXTENT
                                                                      : CANDIDATES - 1;
        uint8 best_sad = (uint8)(UINT_MAX), best_rank = (uint8)(UINT_MAX);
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
                __global const uchar *row = window + r * PITCH + c * CHUNK * 16;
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
                keep_better(sums_lo[k], first_j, first_fit, last_fit, &best_sad, &best_rank);
                keep_better(sums_hi[k], first_j + 8, first_fit, last_fit, &best_sad, &best_rank);
#else
                keep_better(convert_uint8(sums[k].lo), first_j, first_fit, last_fit, &best_sad, &best_rank);
                keep_better(convert_uint8(sums[k].hi), first_j + 8, first_fit, last_fit, &best_sad, &best_rank);
#endif
            }
        }
        /* The best of the 8 lanes, in (SAD, rank) order. */
        const int4 w4 = (best_sad.hi < best_sad.lo) | ((best_sad.hi == best_sad.lo) & (best_rank.hi < best_rank.lo));
        const uint4 sad4 = w4 ? best_sad.hi : best_sad.lo, rank4 = w4 ? best_rank.hi : best_rank.lo;
        const int2 w2 = (sad4.hi < sad4.lo) | ((sad4.hi == sad4.lo) & (rank4.hi < rank4.lo));
        const uint2 sad2 = w2 ? sad4.hi : sad4.lo, rank2 = w2 ? rank4.hi : rank4.lo;
        const bool w1 = sad2.y < sad2.x || (sad2.y == sad2.x && rank2.y < rank2.x);
        uint sad = w1 ? sad2.y : sad2.x, rank = w1 ? rank2.y : rank2.x;
#if ROW_CANDIDATES
        for (int j = ROW_FIRST; j < CANDIDATES; ++j) {
            if (j < first_fit || j > last_fit)
                continue;
            block_row_sums sums = (block_row_sums)(0);
#pragma unroll
            for (int r = 0; r < BLOCK_SIZE; ++r) {
                const block_row a = LOAD_ROW(block + r * PITCH), c = LOAD_ROW(window + r * PITCH + j);
                sums += CONVERT_ROW_SUMS((a > c ? a : c) - (a > c ? c : a));
            }
            const uint candidate_sad = row_total(sums), candidate_rank = (uint)motion_rank(SEARCH_EXTENT - j);
            if (candidate_sad < sad || (candidate_sad == sad && candidate_rank < rank)) {
                sad = candidate_sad;
                rank = candidate_rank;
            }
        }
#endif
        const size_t at = (size_t)b * GRID_SIZE + by * GRID_W + bx;
        motion[at] = motion_of_rank((int)rank);
        cost[at] = (int)sad;
    }
}

__kernel void match_cpu(__global const uchar *restrict prev, __global const uchar *restrict cur,
                        __global int *restrict motion, __global int *restrict cost)
{
    const int bx_first = get_global_id(0) * BLOCKS_PER_ITEM;
    search_blocks(prev, cur, motion, cost, bx_first, min(bx_first + BLOCKS_PER_ITEM, GRID_W), get_global_id(1),
                  get_global_id(2));
}

/* Steps 1-4 in one launch (CPU devices): each work-item greys and downscales the BLOCK_SIZE
 * rows of its block row into cur, then searches the row's blocks. Every pixel of cur it reads
 * it wrote itself, so work-items need no synchronisation; one launch instead of two saves a
 * wake-up of the device's threads, and the rows are still in cache when they are searched.
 * NDRange: (GRID_H, batch). */
__kernel void frame_cpu(__global const uchar *restrict frames, __global const uchar *restrict prev,
                        __global uchar *restrict cur, __global int *restrict motion, __global int *restrict cost)
{
    const int by = get_global_id(0), b = get_global_id(1);
    if (by >= GRID_H)
        return;
    for (int r = 0; r < BLOCK_SIZE; ++r)
        preprocess_row(frames, cur, by * BLOCK_SIZE + r, b);
    search_blocks(prev, cur, motion, cost, 0, GRID_W, by, b);
}
