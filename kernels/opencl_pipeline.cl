/* Steps 1-2 (grey + downscale) and 5-8 (histogram, threshold, mask, projection) for every
 * match variant. Every kernel's last NDRange dimension is the stream of the batch.
 */

/* Grey of one input pixel: OpenCV's 14-bit BT.601 integer formula for BGR, the value for grey. */
uint grey_at(__global const uchar *pixel)
{
#if CHANNELS == 3
    return (1868u * pixel[0] + 9617u * pixel[1] + 4899u * pixel[2] + 8192u) >> 14;
#else
    return pixel[0];
#endif
}

/* Grey and box-downscale the input frames into a processed buffer, one output pixel per
 * work-item (GPUs). Only the GRID_H * BLOCK_SIZE rows the block search reads are computed.
 * NDRange: (PROC_W rounded up, GRID_H * BLOCK_SIZE, batch). */
__kernel void preprocess(__global const uchar *restrict frames, __global uchar *restrict processed)
{
    const int x = get_global_id(0);
    const int y = get_global_id(1);
    const int b = get_global_id(2);
    if (x >= PROC_W || y >= GRID_H * BLOCK_SIZE)
        return;
    __global const uchar *src = frames + b * INPUT_STRIDE + (size_t)y * SCALE * WIDTH * CHANNELS;
    __global uchar *dst = processed + b * FRAME_STRIDE + (size_t)y * PITCH + PAD;
#if SCALE == 1
    dst[x] = (uchar)grey_at(src + (size_t)x * CHANNELS);
#else
    uint sum = 0;
    for (int dy = 0; dy < SCALE; ++dy) {
        __global const uchar *row = src + ((size_t)dy * WIDTH + (size_t)x * SCALE) * CHANNELS;
        for (int dx = 0; dx < SCALE; ++dx)
            sum += grey_at(row + dx * CHANNELS);
    }
    /* Round half up, as the reference's (sum + area // 2) // area. */
    dst[x] = (uchar)((sum + (SCALE * SCALE) / 2) / (SCALE * SCALE));
#endif
}

/* The 8 input pixels from p as grey, in 32-bit lanes: for BGR, 24 bytes split into their
 * channels by swizzles of one 16-byte and one 8-byte load (the weighted sum needs 23 bits). */
uint8 grey8(__global const uchar *p)
{
#if CHANNELS == 3
    const uchar16 a = LOAD16(0, p);
    const uchar8 c = LOAD8(2, p);
    const uint8 blue = convert_uint8((uchar8)(a.s0, a.s3, a.s6, a.s9, a.sc, a.sf, c.s2, c.s5));
    const uint8 green = convert_uint8((uchar8)(a.s1, a.s4, a.s7, a.sa, a.sd, c.s0, c.s3, c.s6));
    const uint8 red = convert_uint8((uchar8)(a.s2, a.s5, a.s8, a.sb, a.se, c.s1, c.s4, c.s7));
    return (1868u * blue + 9617u * green + 4899u * red + 8192u) >> 14;
#else
    return convert_uint8(LOAD8(0, p));
#endif
}

/* The box of 8 / SCALE output pixels from the column sums of 8 input pixels (SCALE divides 8),
 * rounded half up as in preprocess(), stored at dst. */
#define AREA (SCALE * SCALE)
#if SCALE == 1
#define STORE_BOXES(sums, dst) STORE8(convert_uchar8(sums), dst)
#elif SCALE == 2
#define STORE_BOXES(sums, dst) STORE4(convert_uchar4(((sums).even + (sums).odd + AREA / 2) / AREA), dst)
#elif SCALE == 4
#define STORE_BOXES(sums, dst) \
    STORE2(convert_uchar2(((sums).even.even + (sums).even.odd + (sums).odd.even + (sums).odd.odd + AREA / 2) / AREA), dst)
#elif SCALE == 8
#define STORE_BOXES(sums, dst) \
    (*(dst) = (uchar)(((sums).s0 + (sums).s1 + (sums).s2 + (sums).s3 + (sums).s4 + (sums).s5 + (sums).s6 \
                       + (sums).s7 + AREA / 2) / AREA))
#endif

/* preprocess() for CPU devices: one work-item per processed row, in explicit 256-bit vectors
 * (8 input pixels at a time) where SCALE divides 8; PoCL leaves the per-pixel kernel scalar,
 * with byte loads at a stride of 3 * SCALE. The last PROC_W % (8 / SCALE) pixels, and every
 * pixel for other scales, take the per-pixel path.
 * NDRange: (GRID_H * BLOCK_SIZE, batch). */
__kernel void preprocess_rows(__global const uchar *restrict frames, __global uchar *restrict processed)
{
    const int y = get_global_id(0);
    const int b = get_global_id(1);
    if (y >= GRID_H * BLOCK_SIZE)
        return;
    __global const uchar *src = frames + b * INPUT_STRIDE + (size_t)y * SCALE * WIDTH * CHANNELS;
    __global uchar *dst = processed + b * FRAME_STRIDE + (size_t)y * PITCH + PAD;
    int x = 0;
#if 8 % SCALE == 0
    /* Every vector reads input pixels below PROC_W * SCALE <= WIDTH: no load leaves its row. */
    for (; x + 8 / SCALE <= PROC_W; x += 8 / SCALE) {
        __global const uchar *pixels = src + (size_t)x * SCALE * CHANNELS;
        uint8 sums = grey8(pixels);
        for (int dy = 1; dy < SCALE; ++dy)
            sums += grey8(pixels + (size_t)dy * WIDTH * CHANNELS);
        STORE_BOXES(sums, dst + x);
    }
#endif
    for (; x < PROC_W; ++x) {
        uint sum = 0;
        for (int dy = 0; dy < SCALE; ++dy) {
            __global const uchar *row = src + ((size_t)dy * WIDTH + (size_t)x * SCALE) * CHANNELS;
            for (int dx = 0; dx < SCALE; ++dx)
                sum += grey_at(row + dx * CHANNELS);
        }
        dst[x] = (uchar)((sum + AREA / 2) / AREA);
    }
}

/* Reset one stream's small results before the reduction accumulates into them.
 * NDRange: (>= max(BINS, GRID_W), batch). */
__kernel void reduce_clear(__global int *restrict small)
{
    const int i = get_global_id(0);
    __global int *rec = small + get_global_id(1) * SMALL_SIZE;
    if (i < BINS)
        rec[i] = 0;
    if (i < GRID_W) {
        rec[SMALL_PROJECTION + i] = 0;
        rec[SMALL_TOP + i] = GRID_H;
        rec[SMALL_BOTTOM + i] = 0;
    }
}

/* Steps 5-6: the magnitude image and the histogram of |motion|.
 * Each work-group counts its tile of blocks in local memory, then adds each non-empty bin
 * to the stream's histogram with one global atomic.
 * NDRange: (GRID_W rounded up, GRID_H rounded up, batch), local (TILE_X, TILE_Y, 1). */
__kernel void reduce_histogram(__global const int *restrict motion, __global uchar *restrict motion_image,
                               __global int *restrict small)
{
    /* |motion| <= SEARCH_EXTENT, so only SEARCH_EXTENT + 1 bins can be hit; the rest stay 0. */
    __local int counts[SEARCH_EXTENT + 1];
    const int bx = get_global_id(0), by = get_global_id(1), b = get_global_id(2);
    const int lid = get_local_id(1) * get_local_size(0) + get_local_id(0);
    const int group = get_local_size(0) * get_local_size(1);
    for (int i = lid; i <= SEARCH_EXTENT; i += group)
        counts[i] = 0;
    barrier(CLK_LOCAL_MEM_FENCE);
    if (bx < GRID_W && by < GRID_H) {
        const size_t at = (size_t)b * GRID_SIZE + by * GRID_W + bx;
        const int magnitude = abs(motion[at]);
        atomic_inc(&counts[magnitude]);
#if SEARCH_RANGE > 0
        motion_image[at] = (uchar)(magnitude * 255 / SEARCH_RANGE);
#else
        motion_image[at] = 0;
#endif
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    __global int *hist = small + b * SMALL_SIZE;
    for (int i = lid; i <= SEARCH_EXTENT; i += group)
        if (counts[i])
            atomic_add(&hist[i], counts[i]);
}

/* Step 7: the histogram's peak bin, the lowest bin winning ties.
 * NDRange: (THRESHOLD_GROUP, batch), local (THRESHOLD_GROUP, 1); THRESHOLD_GROUP a power of two. */
__kernel void reduce_threshold(__global int *restrict small)
{
    __local int best_count[THRESHOLD_GROUP];
    __local int best_bin[THRESHOLD_GROUP];
    const int lid = get_local_id(0);
    __global int *rec = small + get_global_id(1) * SMALL_SIZE;
    int count = -1, bin = BINS;
    /* Bins beyond SEARCH_EXTENT are empty and can never be the peak of a non-empty grid. */
    for (int i = lid; i <= SEARCH_EXTENT; i += THRESHOLD_GROUP)
        if (rec[i] > count) {
            count = rec[i];
            bin = i;
        }
    best_count[lid] = count;
    best_bin[lid] = bin;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int step = THRESHOLD_GROUP / 2; step > 0; step >>= 1) {
        if (lid < step) {
            const int c = best_count[lid + step], k = best_bin[lid + step];
            if (c > best_count[lid] || (c == best_count[lid] && k < best_bin[lid])) {
                best_count[lid] = c;
                best_bin[lid] = k;
            }
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (lid == 0)
        rec[SMALL_THRESHOLD] = best_bin[0];
}

/* Step 8: mask = |motion| > threshold, and per block column the masked count, the first
 * masked row and one past the last. Partial results per work-group column in local
 * memory, then one global atomic per column and quantity.
 * NDRange: (GRID_W rounded up, GRID_H rounded up, batch), local (TILE_X, TILE_Y, 1). */
__kernel void reduce_mask(__global const int *restrict motion, __global uchar *restrict mask,
                          __global int *restrict small)
{
    __local int column_count[TILE_X];
    __local int column_top[TILE_X];
    __local int column_bottom[TILE_X];
    const int bx = get_global_id(0), by = get_global_id(1), b = get_global_id(2);
    const int lx = get_local_id(0), ly = get_local_id(1);
    __global int *rec = small + b * SMALL_SIZE;
    if (ly == 0) {
        column_count[lx] = 0;
        column_top[lx] = GRID_H;
        column_bottom[lx] = 0;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (bx < GRID_W && by < GRID_H) {
        const size_t at = (size_t)b * GRID_SIZE + by * GRID_W + bx;
        const bool masked = abs(motion[at]) > rec[SMALL_THRESHOLD];
        mask[at] = masked;
        if (masked) {
            atomic_inc(&column_count[lx]);
            atomic_min(&column_top[lx], by);
            atomic_max(&column_bottom[lx], by + 1);
        }
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (ly == 0 && bx < GRID_W && column_count[lx]) {
        atomic_add(&rec[SMALL_PROJECTION + bx], column_count[lx]);
        atomic_min(&rec[SMALL_TOP + bx], column_top[lx]);
        atomic_max(&rec[SMALL_BOTTOM + bx], column_bottom[lx]);
    }
}

/* Steps 5-8 in one launch for CPU devices, one work-item per stream: the grid is small beside
 * the search, so one core walks it in a few microseconds, less than the three launches and the
 * local-memory atomics the work-group kernels above cost there.
 * NDRange: (batch), local (1). */
__kernel void reduce_stream(__global const int *restrict motion, __global uchar *restrict motion_image,
                            __global uchar *restrict mask, __global int *restrict small)
{
    const size_t first = get_global_id(0) * (size_t)GRID_SIZE;
    __global const int *field = motion + first;
    __global uchar *image = motion_image + first;
    __global uchar *masked = mask + first;
    __global int *rec = small + get_global_id(0) * SMALL_SIZE;

    for (int i = 0; i < BINS; ++i)
        rec[i] = 0;
    for (int i = 0; i < GRID_SIZE; ++i) {
        const int magnitude = abs(field[i]);
        ++rec[magnitude];
#if SEARCH_RANGE > 0
        image[i] = (uchar)(magnitude * 255 / SEARCH_RANGE);
#else
        image[i] = 0;
#endif
    }
    /* The lowest of the highest bins; bins beyond SEARCH_EXTENT are empty. */
    int threshold = 0;
    for (int i = 1; i <= SEARCH_EXTENT; ++i)
        if (rec[i] > rec[threshold])
            threshold = i;
    rec[SMALL_THRESHOLD] = threshold;

    __global int *projection = rec + SMALL_PROJECTION, *top = rec + SMALL_TOP, *bottom = rec + SMALL_BOTTOM;
    for (int x = 0; x < GRID_W; ++x) {
        projection[x] = 0;
        top[x] = GRID_H;
        bottom[x] = 0;
    }
    for (int y = 0; y < GRID_H; ++y)
        for (int x = 0; x < GRID_W; ++x) {
            const bool moving = abs(field[y * GRID_W + x]) > threshold;
            masked[y * GRID_W + x] = moving;
            if (moving) {
                ++projection[x];
                top[x] = min(top[x], y);
                bottom[x] = y + 1;
            }
        }
}
