/* Step 3b, the vertical registration of the previous frame (docs/ALGORITHM.md), shared by
 * every match variant and built only for streams whose geometry asks for it (VERTICAL_RANGE
 * > 0): the current frame's row sums right after its preprocessing; before the search, the
 * cost of every shift for each part of the rows, then the previous frame copied row by row
 * at the chosen shift into the buffer the search reads. Sums and costs are exact integers
 * and the shift is chosen in the reference's order, so it is the reference's shift.
 * Every kernel's last NDRange dimension is the stream of the batch.
 */

#define ROWS (GRID_H * BLOCK_SIZE)
#define SHIFTS (2 * VERTICAL_RANGE + 1)
#define HALF (ROWS / 2)

/* The shift of rank k in the order 0, -1, +1, -2, +2, ... (the reference's motion_order). */
inline int shift_of_rank(const int k)
{
    return (k & 1) ? -((k + 1) >> 1) : (k >> 1);
}

/* The sum of each searched row of a processed frame. NDRange: (ROWS, batch). */
__kernel void row_sums(__global const uchar *restrict processed, __global int *restrict sums)
{
    const int y = get_global_id(0), b = get_global_id(1);
    if (y >= ROWS)
        return;
    __global const uchar *row = processed + b * FRAME_STRIDE + (size_t)y * PITCH + PAD;
    int sum = 0;  /* at most 255 * PROC_W */
    for (int x = 0; x < PROC_W; ++x)
        sum += row[x];
    sums[b * ROWS + y] = sum;
}

/* costs[b][part][k]: how badly the row sums of the top (part 0: rows VERTICAL_RANGE .. HALF - 1)
 * or bottom half (part 1: rows HALF .. ROWS - VERTICAL_RANGE - 1) disagree at the shift of rank k.
 * NDRange: (SHIFTS, 2, batch). */
__kernel void shift_costs(__global const int *restrict previous, __global const int *restrict current,
                          __global long *restrict costs)
{
    const int k = get_global_id(0), part = get_global_id(1), b = get_global_id(2);
    if (k >= SHIFTS)
        return;
    const int dy = shift_of_rank(k);
    const int lo = part ? HALF : VERTICAL_RANGE, hi = part ? ROWS - VERTICAL_RANGE : HALF;
    __global const int *p = previous + b * ROWS, *c = current + b * ROWS;
    long cost = 0;
    for (int y = lo; y < hi; ++y)
        cost += abs(c[y] - p[y + dy]);
    costs[(b * 2 + part) * SHIFTS + k] = cost;
}

/* Each half's cheapest shift, the first (lowest rank) of equal costs; the shift where the
 * halves agree, else 0. */
inline int chosen_shift(__global const long *restrict costs)
{
    int best[2];
    for (int part = 0; part < 2; ++part) {
        __global const long *c = costs + part * SHIFTS;
        int k_best = 0;
        for (int k = 1; k < SHIFTS; ++k)
            if (c[k] < c[k_best])
                k_best = k;
        best[part] = k_best;
    }
    return best[0] == best[1] ? shift_of_rank(best[0]) : 0;
}

/* registered[y] = previous[clamp(y + dy, 0, ROWS - 1)], whole rows of PITCH bytes (the
 * padding columns are zero in both). NDRange: (ROWS, batch). */
__kernel void register_rows(__global const uchar *restrict previous, __global const long *restrict costs,
                            __global uchar *restrict registered)
{
    const int y = get_global_id(0), b = get_global_id(1);
    if (y >= ROWS)
        return;
    const int from = clamp(y + chosen_shift(costs + b * 2 * SHIFTS), 0, ROWS - 1);
    /* PITCH is a multiple of 64 and every buffer starts aligned, so rows copy as uchar16. */
    __global const uchar16 *src = (__global const uchar16 *)(previous + b * FRAME_STRIDE + (size_t)from * PITCH);
    __global uchar16 *dst = (__global uchar16 *)(registered + b * FRAME_STRIDE + (size_t)y * PITCH);
    for (int i = 0; i < PITCH / 16; ++i)
        dst[i] = src[i];
}
