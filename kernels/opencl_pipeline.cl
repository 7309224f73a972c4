/* Steps 1-2 (grey + downscale), 5-8 (histogram, threshold, mask, projection) and, for
 * confidence streams, 4c (textures) for every match variant. Every kernel's last NDRange
 * dimension is the stream of the batch.
 */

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

/* preprocess() for CPU devices: one work-item per processed row (preprocess_row()).
 * NDRange: (GRID_H * BLOCK_SIZE, batch). */
__kernel void preprocess_rows(__global const uchar *restrict frames, __global uchar *restrict processed)
{
    const int y = get_global_id(0);
    if (y < GRID_H * BLOCK_SIZE)
        preprocess_row(frames, processed, y, get_global_id(1));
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
__kernel void reduce_histogram(__global int *restrict maps, __global int *restrict small)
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
        const int i = by * GRID_W + bx;
        const int magnitude = abs(maps[MAP_AT(b, PLANE_MOTION, i)]);
        atomic_inc(&counts[magnitude]);
#if SEARCH_RANGE > 0
        maps[MAP_AT(b, PLANE_IMAGE, i)] = magnitude * 255 / SEARCH_RANGE;
#else
        maps[MAP_AT(b, PLANE_IMAGE, i)] = 0;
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
__kernel void reduce_mask(__global int *restrict maps, __global int *restrict small)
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
        const int i = by * GRID_W + bx;
        const bool masked = abs(maps[MAP_AT(b, PLANE_MOTION, i)]) > rec[SMALL_THRESHOLD];
        maps[MAP_AT(b, PLANE_MASK, i)] = masked;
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

/* Steps 5-8 in one launch for CPU devices, one work-item per stream (reduce_serial()).
 * NDRange: (batch), local (1). */
__kernel void reduce_stream(__global int *restrict maps, __global int *restrict small)
{
    reduce_serial(maps, small, get_global_id(0));
}

#ifdef CONFIDENCE
/* Step 4c: the textures of every block of the current processed frame, one work-item per block
 * (GPUs). NDRange: (GRID_W rounded up, GRID_H rounded up, batch). */
__kernel void texture(__global const uchar *restrict processed, __global int *restrict maps)
{
    const int bx = get_global_id(0), by = get_global_id(1), b = get_global_id(2);
    if (bx >= GRID_W || by >= GRID_H)
        return;
    __global const uchar *block = processed + b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD + bx * BLOCK_SIZE;
    store_textures(block, maps, b, by * GRID_W + bx);
}

/* texture() for CPU devices: one work-item per block row (texture_row()). NDRange: (GRID_H, batch). */
__kernel void texture_rows(__global const uchar *restrict processed, __global int *restrict maps)
{
    const int by = get_global_id(0);
    if (by < GRID_H)
        texture_row(processed, maps, by, get_global_id(1));
}
#endif
