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
void reduce_serial(__global const int *restrict motion, __global uchar *restrict motion_image,
                   __global uchar *restrict mask, __global int *restrict small, int b)
{
    const size_t first = b * (size_t)GRID_SIZE;
    __global const int *field = motion + first;
    __global uchar *image = motion_image + first;
    __global uchar *masked = mask + first;
    __global int *rec = small + b * SMALL_SIZE;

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
