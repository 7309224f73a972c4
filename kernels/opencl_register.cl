/* Step 3b, the vertical registration of the previous frame (docs/ALGORITHM.md), shared by
 * every match variant and built only for streams whose geometry asks for it (VERTICAL_RANGE
 * > 0): the current frame's row sums right after its preprocessing; before the search, the
 * shift chosen from the two frames' row sums, then the previous frame copied row by row at
 * that shift into the buffer the search reads (or, for the cpu variant, the shift alone: its
 * search reads the previous rows at the shift itself). Sums and costs are exact
 * integers and the shift is chosen in the reference's order, so it is the reference's shift.
 * Every kernel's last NDRange dimension is the stream of the batch.
 */

/* ROWS, SHIFTS, HALF and row_sum() are opencl_common.cl's. */

/* The sum of each searched row of a processed frame. NDRange: (ROWS, batch). */
__kernel void row_sums(__global const uchar *restrict processed, __global int *restrict sums)
{
    const int y = get_global_id(0), b = get_global_id(1);
    if (y < ROWS)
        sums[b * ROWS + y] = row_sum(processed, y, b);
}

/* The cost of the shift dy over rows lo .. hi - 1: sum |current[y] - previous[y + dy]|. */
inline long shift_cost(__global const int *restrict previous, __global const int *restrict current, int dy,
                       int lo, int hi)
{
    long cost = 0;
    for (int y = lo; y < hi; ++y)
        cost += abs(current[y] - previous[y + dy]);
    return cost;
}

/* shifts[b]: the rows stream b's previous frame moves by. Each half of the searched rows (top:
 * VERTICAL_RANGE .. HALF - 1, bottom: HALF .. ROWS - VERTICAL_RANGE - 1) takes its cheapest shift,
 * visited in the order 0, -1, +1, -2, +2, ... so that the first of equal costs wins; the shift
 * where the halves agree, else 0. A few thousand additions: one work-item per stream.
 * NDRange: (batch). */
__kernel void vertical_shift(__global const int *restrict previous, __global const int *restrict current,
                             __global int *restrict shifts)
{
    const int b = get_global_id(0);
    __global const int *p = previous + b * ROWS, *c = current + b * ROWS;
    long top_cost = shift_cost(p, c, 0, VERTICAL_RANGE, HALF);
    long bottom_cost = shift_cost(p, c, 0, HALF, ROWS - VERTICAL_RANGE);
    int top = 0, bottom = 0;
    for (int m = 1; m <= VERTICAL_RANGE; ++m) {
        for (int dy = -m; dy <= m; dy += 2 * m) {
            const long top_dy = shift_cost(p, c, dy, VERTICAL_RANGE, HALF);
            const long bottom_dy = shift_cost(p, c, dy, HALF, ROWS - VERTICAL_RANGE);
            if (top_dy < top_cost) {
                top_cost = top_dy;
                top = dy;
            }
            if (bottom_dy < bottom_cost) {
                bottom_cost = bottom_dy;
                bottom = dy;
            }
        }
    }
    shifts[b] = top == bottom ? top : 0;
}

/* registered[y] = previous[clamp(y + dy, 0, ROWS - 1)], whole rows of PITCH bytes (the
 * padding columns are zero in both). NDRange: (ROWS, batch). */
__kernel void register_rows(__global const uchar *restrict previous, __global const int *restrict shifts,
                            __global uchar *restrict registered)
{
    const int y = get_global_id(0), b = get_global_id(1);
    if (y >= ROWS)
        return;
    const int from = clamp(y + shifts[b], 0, ROWS - 1);
    /* PITCH is a multiple of 64 and every buffer starts aligned, so rows copy as uchar16. */
    __global const uchar16 *src = (__global const uchar16 *)(previous + b * FRAME_STRIDE + (size_t)from * PITCH);
    __global uchar16 *dst = (__global uchar16 *)(registered + b * FRAME_STRIDE + (size_t)y * PITCH);
    for (int i = 0; i < PITCH / 16; ++i)
        dst[i] = src[i];
}
