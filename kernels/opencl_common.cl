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
