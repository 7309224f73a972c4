/* Shared by every bbme OpenCL program; prepended to each program's source.
 *
 * Geometry arrives as -D defines so that loops have constant trip counts:
 *   HEIGHT, WIDTH, CHANNELS   input frame (bytes, interleaved BGR when CHANNELS == 3)
 *   SCALE                     integer downscale factor
 *   PROC_H, PROC_W            processed grey frame
 *   PITCH, PAD                row pitch of a processed buffer and the column of pixel x = 0
 *   BLOCK_SIZE, SEARCH_RANGE  S and R
 *   SEARCH_EXTENT             min(R, PROC_W - S): no offset beyond it fits in the frame
 *   GRID_H, GRID_W            block grid
 *   BINS                      histogram bins, R + 1
 *   MAPS_PLANES               int32 planes of a stream's grid maps: 4, or 7 for a confidence stream
 *
 * A confidence stream (docs/ALGORITHM.md steps 4b and 4c) also defines CONFIDENCE, and
 * RANK_BITS and WIDE_KEYS for its packed search keys (see below); the code for it is compiled
 * for confidence streams only.
 *
 * Besides the macros and the tie-break helpers it holds the per-row preprocessing and the
 * serial reduction of CPU devices, which both opencl_pipeline.cl and the whole-frame kernel of
 * opencl_cpu.cl call. UNALIGNED_VECTOR_LOADS (CPU devices) selects plain unaligned vector
 * accesses over vloadN()/vstoreN().
 */

/* One stream's processed frame: PROC_H rows of PITCH bytes, pixel x of row y at y * PITCH + PAD + x. */
#define FRAME_STRIDE ((size_t)PROC_H * PITCH)
#define INPUT_STRIDE ((size_t)HEIGHT * WIDTH * CHANNELS)
#define GRID_SIZE (GRID_H * GRID_W)
/* Number of candidate offsets d = -SEARCH_EXTENT .. SEARCH_EXTENT. */
#define CANDIDATES (2 * SEARCH_EXTENT + 1)

/* The small results of one stream, in one int32 record so that they come back in one read:
 * histogram[BINS], threshold, projection[GRID_W], column_top[GRID_W], column_bottom[GRID_W]. */
#define SMALL_THRESHOLD BINS
#define SMALL_PROJECTION (BINS + 1)
#define SMALL_TOP (SMALL_PROJECTION + GRID_W)
#define SMALL_BOTTOM (SMALL_TOP + GRID_W)
#define SMALL_SIZE (SMALL_BOTTOM + GRID_W)

/* The grid maps of every stream in one buffer, so that they come back in one read: per stream
 * MAPS_PLANES planes of GRID_SIZE int32 (motion, cost, mask, motion image, then for a
 * confidence stream the runner-up cost and the horizontal and vertical texture);
 * MAP_AT(b, plane, i) indexes block i (by * GRID_W + bx) of plane `plane` of stream b. */
#define PLANE_MOTION 0
#define PLANE_COST 1
#define PLANE_MASK 2
#define PLANE_IMAGE 3
#define PLANE_SECOND 4
#define PLANE_TEXTURE 5
#define PLANE_VERTICAL_TEXTURE 6
#define MAPS_STRIDE ((size_t)MAPS_PLANES * GRID_SIZE)
#define MAP_AT(b, plane, i) ((size_t)(b) * MAPS_STRIDE + (size_t)(plane) * GRID_SIZE + (size_t)(i))

/* Tie-break rank of a motion (bbme.reference.motion_rank): 0, -1, +1, -2, +2 ... -> 0, 1, 2, 3, 4 ... */
int motion_rank(int m) { return m >= 0 ? 2 * m : -2 * m - 1; }

/* The motion of a rank: the inverse of motion_rank. */
int motion_of_rank(int rank) { return (rank & 1) ? -((rank + 1) >> 1) : (rank >> 1); }

/* Offset d fits when the candidate block x0 + d .. x0 + d + BLOCK_SIZE - 1 lies inside the frame. */
bool offset_fits(int x0, int d) { return x0 + d >= 0 && x0 + d + BLOCK_SIZE <= PROC_W; }

/* |a - b| of two pixels. Plain operators rather than abs_diff(), which PoCL calls out of line. */
uint pixel_difference(uint a, uint b) { return a > b ? a - b : b - a; }

/* Unaligned vector loads and stores. PoCL calls its vloadN()/vstoreN() out of line (a call and
 * a vzeroupper each); dereferencing a 1-byte-aligned vector type is a single unaligned vector
 * instruction. Devices for which the host does not define UNALIGNED_VECTOR_LOADS keep the
 * built-ins. LOADn(k, p) reads the k-th n-byte vector from p, STOREn(v, p) writes v at p. */
#ifdef UNALIGNED_VECTOR_LOADS
typedef uchar4 __attribute__((aligned(1))) unaligned_uchar4;
typedef uchar8 __attribute__((aligned(1))) unaligned_uchar8;
typedef uchar16 __attribute__((aligned(1))) unaligned_uchar16;
typedef ushort __attribute__((aligned(1))) unaligned_ushort;
#define LOAD8(k, p) (((__global const unaligned_uchar8 *)(p))[k])
#define LOAD16(k, p) (((__global const unaligned_uchar16 *)(p))[k])
#define STORE2(v, p) (*(__global unaligned_ushort *)(p) = as_ushort(v))
#define STORE4(v, p) (*(__global unaligned_uchar4 *)(p) = (v))
#define STORE8(v, p) (*(__global unaligned_uchar8 *)(p) = (v))
#else
#define LOAD8(k, p) vload8(k, p)
#define LOAD16(k, p) vload16(k, p)
#define STORE2(v, p) vstore2(v, 0, p)
#define STORE4(v, p) vstore4(v, 0, p)
#define STORE8(v, p) vstore8(v, 0, p)
#endif

/* Grey of one input pixel: OpenCV's 14-bit BT.601 integer formula for BGR, the value for grey. */
uint grey_at(__global const uchar *pixel)
{
#if CHANNELS == 3
    return (1868u * pixel[0] + 9617u * pixel[1] + 4899u * pixel[2] + 8192u) >> 14;
#else
    return pixel[0];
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

/* Grey and box-downscale processed row y of stream b, for CPU devices: explicit 256-bit vectors
 * (8 input pixels at a time) where SCALE divides 8, since PoCL leaves a per-pixel kernel scalar
 * with byte loads at a stride of 3 * SCALE. The last PROC_W % (8 / SCALE) pixels, and every
 * pixel for other scales, take the per-pixel path. */
void preprocess_row(__global const uchar *restrict frames, __global uchar *restrict processed, int y, int b)
{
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

/* Steps 5-8 of stream b by one work-item, for CPU devices: the grid is small beside the search,
 * so one core walks it in microseconds, less than the launches and the local-memory atomics of
 * the work-group kernels of opencl_pipeline.cl cost there. */
void reduce_serial(__global int *restrict maps, __global int *restrict small, int b)
{
    __global const int *field = maps + MAP_AT(b, PLANE_MOTION, 0);
    __global int *image = maps + MAP_AT(b, PLANE_IMAGE, 0);
    __global int *masked = maps + MAP_AT(b, PLANE_MASK, 0);
    __global int *rec = small + b * SMALL_SIZE;

    for (int i = 0; i < BINS; ++i)
        rec[i] = 0;
    for (int i = 0; i < GRID_SIZE; ++i) {
        const int magnitude = abs(field[i]);
        ++rec[magnitude];
#if SEARCH_RANGE > 0
        image[i] = magnitude * 255 / SEARCH_RANGE;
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

/* The total of the lanes of a vector of 16-bit sums that fit 16 bits together. */
uint total_of_lanes8(ushort8 sums)
{
    const ushort4 four = sums.lo + sums.hi;
    const ushort2 two = four.lo + four.hi;
    return (uint)two.x + two.y;
}

uint total_of_lanes16(ushort16 sums)
{
    const ushort8 eight = sums.lo + sums.hi;
    return total_of_lanes8(eight);
}

#ifdef CONFIDENCE
/* ---- Match confidence (docs/ALGORITHM.md steps 4b and 4c), for confidence streams only ---- */

/* Step 4b's "no candidate more than one pixel from the winner" (bbme.reference.NO_RUNNER_UP). */
#define NO_RUNNER_UP INT_MAX

/* Packed search keys: (SAD << RANK_BITS) | rank, RANK_BITS the bit length of 2 * SEARCH_EXTENT,
 * so that of two candidates the smaller key is the one the search prefers, the smaller
 * (SAD, rank). 32-bit keys where the largest one stays below UINT_MAX, else 64-bit (WIDE_KEYS);
 * the all-ones key, above every real one, stands for "no candidate". Keys of distinct
 * candidates differ (their ranks do), so every ordering below is strict and exact. */
#if WIDE_KEYS
typedef ulong search_key;
#define KEY_NONE ULONG_MAX
#else
typedef uint search_key;
#define KEY_NONE UINT_MAX
#endif
#define RANK_MASK ((((search_key)1) << RANK_BITS) - 1)

search_key make_key(uint sad, uint rank) { return ((search_key)sad << RANK_BITS) | rank; }
uint key_sad(search_key key) { return (uint)(key >> RANK_BITS); }
int key_motion(search_key key) { return motion_of_rank((int)(key & RANK_MASK)); }

/* Insert key into top[0] < top[1] < top[2] < top[3], the four smallest keys so far; branch-free:
 * each place takes the larger of the key and the place above it, unless that is larger still. */
void keep_four(search_key *top, search_key key)
{
    top[3] = min(top[3], max(top[2], key));
    top[2] = min(top[2], max(top[1], key));
    top[1] = min(top[1], max(top[0], key));
    top[0] = min(top[0], key);
}

/* Step 4b from a block's four best keys, best first: the SAD of the first whose motion lies more
 * than one pixel from the winner's. Every candidate better than the best such one is the winner
 * or one of its two neighbours, so the best such one is among the four (ALGORITHM.md 4b). */
int runner_up_of_four(const search_key *top)
{
    const int winner = key_motion(top[0]);
    for (int k = 1; k < 4; ++k)
        if (top[k] != KEY_NONE && abs(key_motion(top[k]) - winner) > 1)
            return (int)key_sad(top[k]);
    return NO_RUNNER_UP;
}

/* Motion, cost and runner-up of block i of stream b from its four best keys. */
void store_four(__global int *maps, int b, int i, const search_key *top)
{
    maps[MAP_AT(b, PLANE_MOTION, i)] = key_motion(top[0]);
    maps[MAP_AT(b, PLANE_COST, i)] = (int)key_sad(top[0]);
    maps[MAP_AT(b, PLANE_SECOND, i)] = runner_up_of_four(top);
}

/* Step 4c for the block whose top-left pixel is at `block` (rows PITCH apart): the sum over its
 * rows of |p[x + 1] - p[x]| for its S - 1 pairs of adjacent pixels. For S = 8 and 16 a row is one
 * vector compared with itself shifted by one lane; its last lane meets itself, adding 0. */
uint block_texture(__global const uchar *block)
{
#if BLOCK_SIZE == 8
    ushort8 sums = (ushort8)(0);
    for (int r = 0; r < BLOCK_SIZE; ++r) {
        const uchar8 a = LOAD8(0, block + r * PITCH), next = a.s12345677;
        sums += convert_ushort8((a > next ? a : next) - (a > next ? next : a));
    }
    return total_of_lanes8(sums);
#elif BLOCK_SIZE == 16
    ushort16 sums = (ushort16)(0);
    for (int r = 0; r < BLOCK_SIZE; ++r) {
        const uchar16 a = LOAD16(0, block + r * PITCH), next = a.s123456789abcdeff;
        sums += convert_ushort16((a > next ? a : next) - (a > next ? next : a));
    }
    return total_of_lanes16(sums);
#else
    uint sum = 0;
    for (int r = 0; r < BLOCK_SIZE; ++r)
        for (int i = 0; i + 1 < BLOCK_SIZE; ++i)
            sum += pixel_difference(block[r * PITCH + i + 1], block[r * PITCH + i]);
    return sum;
#endif
}

/* Step 4c's vertical texture of the block at `block`: the sum over its columns of |p[y + 1] - p[y]|
 * for its S - 1 pairs of vertically adjacent pixels. For S = 8 and 16 a row is one vector. */
uint block_vertical_texture(__global const uchar *block)
{
#if BLOCK_SIZE == 8
    ushort8 sums = (ushort8)(0);
    uchar8 above = LOAD8(0, block);
    for (int r = 1; r < BLOCK_SIZE; ++r) {
        const uchar8 a = LOAD8(0, block + r * PITCH);
        sums += convert_ushort8((a > above ? a : above) - (a > above ? above : a));
        above = a;
    }
    return total_of_lanes8(sums);
#elif BLOCK_SIZE == 16
    ushort16 sums = (ushort16)(0);
    uchar16 above = LOAD16(0, block);
    for (int r = 1; r < BLOCK_SIZE; ++r) {
        const uchar16 a = LOAD16(0, block + r * PITCH);
        sums += convert_ushort16((a > above ? a : above) - (a > above ? above : a));
        above = a;
    }
    return total_of_lanes16(sums);
#else
    uint sum = 0;
    for (int r = 0; r + 1 < BLOCK_SIZE; ++r)
        for (int i = 0; i < BLOCK_SIZE; ++i)
            sum += pixel_difference(block[(r + 1) * PITCH + i], block[r * PITCH + i]);
    return sum;
#endif
}

/* Both textures of block i of stream b, whose top-left pixel is at `block`. */
void store_textures(__global const uchar *block, __global int *restrict maps, int b, int i)
{
    maps[MAP_AT(b, PLANE_TEXTURE, i)] = (int)block_texture(block);
    maps[MAP_AT(b, PLANE_VERTICAL_TEXTURE, i)] = (int)block_vertical_texture(block);
}

/* The textures of every block of block row by of stream b of a processed frame. */
void texture_row(__global const uchar *restrict processed, __global int *restrict maps, int by, int b)
{
    __global const uchar *row = processed + b * FRAME_STRIDE + (size_t)by * BLOCK_SIZE * PITCH + PAD;
    for (int bx = 0; bx < GRID_W; ++bx)
        store_textures(row + bx * BLOCK_SIZE, maps, b, by * GRID_W + bx);
}
#endif

#if defined(VERTICAL_RANGE) && VERTICAL_RANGE > 0
/* Step 3b (docs/ALGORITHM.md), for the programs of registering streams. */
#define ROWS (GRID_H * BLOCK_SIZE)
#define SHIFTS (2 * VERTICAL_RANGE + 1)
#define HALF (ROWS / 2)

/* The sum of processed row y of stream b (at most 255 * PROC_W), 16 pixels a step. */
inline int row_sum(__global const uchar *restrict processed, int y, int b)
{
    __global const uchar *row = processed + b * FRAME_STRIDE + (size_t)y * PITCH + PAD;
    /* Two 256-bit accumulators: wider vectors pass badly through PoCL's built-ins with AVX2. */
    uint8 lanes_lo = (uint8)(0), lanes_hi = (uint8)(0);
    int x = 0;
    for (; x + 16 <= PROC_W; x += 16) {
        const uchar16 pixels = vload16(0, row + x);
        lanes_lo += convert_uint8(pixels.lo);
        lanes_hi += convert_uint8(pixels.hi);
    }
    const uint8 half_lanes = lanes_lo + lanes_hi;
    uint4 quarter = half_lanes.lo + half_lanes.hi;
    uint2 pair = quarter.lo + quarter.hi;
    int sum = (int)(pair.x + pair.y);
    for (; x < PROC_W; ++x)
        sum += row[x];
    return sum;
}
#endif
