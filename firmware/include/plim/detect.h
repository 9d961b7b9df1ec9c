/*
 * plim/detect.h - absolute position from one line profile (fixed point).
 *
 * Input: a line profile of N unsigned samples (docs/conventions.md section 3: sample i
 * integrates sensor coordinate [i, i+1), bright = large, reference point at
 * N/2). Output: the tape coordinate under the reference point, in bits
 * (Q16.16) and in nanometres, with the evidence behind it.
 *
 * Stages (one file each in firmware/src/det/): condition.c (levels, noise,
 * derivative), edges.c (transitions, sub-pixel), grid.c (bit grid: integer
 * bit steps between edges, polynomial model of the scale across the view),
 * slice.c (bits with a confidence each), decode.c (LFSR state lookup, vote
 * over every window in view, full check at the winning offsets, direction),
 * refine.c (every transition the decoded sequence predicts, re-located and
 * fitted), integrity.c (the false-reading bound), detect.c (the pipeline,
 * the validity rules, the reading's uncertainty), marker.c (the report's
 * marker mode). plim_det_run_prior() decodes against a prior (tracking).
 *
 * No heap, integers only: the caller passes a workspace of
 * plim_det_work_bytes(N) bytes (PLIM_DET_WORK_BYTES(N) for static buffers),
 * time is linear in N. Q formats are named in each field: Q16 means a value
 * times 65536 in an integer (Q16.16).
 */
#ifndef PLIM_DETECT_H
#define PLIM_DETECT_H

#include <stddef.h>
#include <stdint.h>

#include "plim/error.h"
#include "plim/seq.h"

#ifdef __cplusplus
extern "C" {
#endif

#define PLIM_DET_MIN_SAMPLES 128u
#define PLIM_DET_MAX_SAMPLES 4096u

/* Capacity per profile: cells (bits) and edges (transitions). A cell is at
 * least 2 px (the envelope's 2.5 px less the scale change across the view);
 * an m-sequence has about one transition per two bits. */
#define PLIM_DET_MAX_CELLS(n) ((size_t)(n) / 2u + 8u)
#define PLIM_DET_MAX_EDGES(n) ((size_t)(n) / 4u + 16u)

/* Workspace bytes for a profile of n samples: per edge 4 (position) + 2
 * (grid index) + 1 (amplitude) + 1 (flags) bytes; per cell 2 (level) bytes
 * and 2 bits (value, erasure); rounded up to 8 bytes. 12,952 bytes for
 * n = 4096, 3,352 for n = 1024. */
#define PLIM_DET_WORK_BYTES(n)                                              \
    ((((PLIM_DET_MAX_EDGES(n) * 8u) + PLIM_DET_MAX_CELLS(n) * 2u +          \
       8u * ((PLIM_DET_MAX_CELLS(n) + 31u) / 32u)) + 7u) & ~(size_t)7u)

size_t plim_det_work_bytes(uint32_t n);

/* Why a reading is or is not valid. */
typedef enum plim_det_status {
    PLIM_DET_OK = 0,        /* valid reading */
    PLIM_DET_NO_TAPE,       /* no regular bar structure (too few edges) */
    PLIM_DET_FEW_BITS,      /* fewer bits in view than min_bits */
    PLIM_DET_NOT_FOUND,     /* no offset of the sequence within the error bound */
    PLIM_DET_AMBIGUOUS,     /* a second offset nearly as good (margin too small) */
    PLIM_DET_BAD_FIT,       /* edges off the bit grid (residual too large) */
    PLIM_DET_FLAT,          /* constant profile */
    PLIM_DET_SATURATED,     /* clipped at full scale over a large part */
    PLIM_DET_BAD_INPUT      /* NULL, N outside 128..4096, workspace too small */
} plim_det_status_t;

/* Short code for a status ("ok", "no_tape", ...), as plim-detect prints. */
const char *plim_det_status_name(int status);

typedef struct plim_det_config {
    /* The tape's sequence (position mode). Required. */
    const plim_seq_t *seq;
    /* Bit pitch, micrometres. Default 1000. Only scales position_nm. */
    uint32_t pitch_um;
    /* Fewest bits in view for a valid reading. Default 24. For the default
     * tape the bound below is the tighter test: 31 clean bits reach 2^-14.
     * Lower: readings from smaller views where the bound allows them. */
    uint32_t min_bits;
    /* A reading is valid only if log2 of its false-reading bound (see
     * integrity.c) is at most this, Q16. Default -14 << 16 (6.1e-5 per
     * reading; 32 error-free bits of family 16 give 2^-15). More negative:
     * fewer tolerated bit errors, lower availability with dirt. */
    int32_t max_false_log2_q16;
    /* Largest RMS residual of the edges about the fitted grid, bits Q16.
     * Default 0.15 bit. Smaller: rejects more blurred or noisy views. */
    uint32_t max_resid_q16;
    /* The runner-up offset must disagree with the view in at least this
     * many more bits than the winner. Default 4. */
    uint32_t min_margin;
    /* Highest degree of the polynomial grid model G(u) (1..5). Tilt makes a
     * quadratic, lens distortion a cubic, both together a quartic term that
     * reaches 0.03 bit at the reference point for N = 4096 (docs/conventions.md section 4).
     * Default 4 (3 for N < 512, where the quartic term is below 0.01 bit and
     * a lower degree carries less noise); 1 assumes a uniform scale. */
    uint32_t fit_degree;
    /* At most this percentage of the bits in view may disagree with the
     * sequence (0..50). Default 12: dirt on 15 % of the view flips about
     * half of the bits under it. The bound above covers random bits; this
     * limit covers a grid that slipped, whose bits are not random. */
    uint32_t max_error_pct;
    /* At least this percentage of the transitions the decoded sequence
     * predicts must be found on the refined grid (0..100). Default 70. */
    uint32_t min_coverage_pct;
} plim_det_config_t;

/* Fill `cfg` with the defaults above for sequence `seq`. */
void plim_det_config_default(plim_det_config_t *cfg, const plim_seq_t *seq);

/* Whether the detector takes `cfg`: PLIM_OK, PLIM_E_NULL (cfg or its
 * sequence NULL) or PLIM_E_CONFIG, the check plim_det_run() makes before it
 * reads a profile. */
int plim_det_config_check(const plim_det_config_t *cfg);

typedef struct plim_det_result {
    int32_t status;          /* plim_det_status_t */
    uint8_t valid;           /* 1 when status == PLIM_DET_OK */
    uint8_t reverse;         /* 1: tape coordinate falls with sample index */
    int64_t position_q16;    /* tape coordinate under the reference point, bits Q16 */
    int64_t position_nm;     /* the same times the pitch, nanometres */
    int32_t bit_index;       /* floor(position): the bit under the reference point */
    uint32_t ppb_q16;        /* pixels per bit at the reference point, Q16 */
    uint32_t quality_q16;    /* 0..65536: evidence, see detect.c */
    uint32_t bits;           /* bits in view that were decoded */
    uint32_t erased;         /* of those, grey bits left out of the evidence */
    uint32_t errors;         /* of the others, bits disagreeing with the sequence */
    uint32_t edges;          /* transitions used in the final fit */
    uint32_t resid_q16;      /* RMS edge residual about the grid, bits Q16 */
    int32_t false_log2_q16;  /* log2 of the false-reading bound, Q16 */
    uint32_t margin;         /* runner-up errors minus winner errors */
    uint32_t candidates;     /* offsets the bound counted: 2(2^M-1) cold, the prior's window tracked;
                              * a part of the view, times the parts it was chosen from (at most
                              * 2^32 - 1 here: false_log2_q16 counts them in 64 bits) */
    uint32_t sigma_q16;      /* standard uncertainty of position_q16, bits Q16 (valid readings; 0 otherwise) */
    uint8_t tracked;         /* 1: decoded against a prior */
} plim_det_result_t;
/* candidates is 0 when nothing was decoded (no grid, too few bits); tracked
 * is 1 for every plim_det_run_prior() call with a prior, whatever came of
 * it. sigma_q16 is calibrated against the truth over the envelope
 * (docs/detector.md, "sigma"): |error| <= 2 sigma for about 96 % of the
 * valid readings, <= 3 sigma for 99.5 % or more. */

/* sizeof the two structs, for foreign-function callers (host/plim/native.py). */
size_t plim_det_sizeof_config(void);
size_t plim_det_sizeof_result(void);

/* Validity (detect.c): bits >= min_bits, log2 bound <= max_false_log2,
 * errors <= max_error_pct of the bits (both counted again on the refined
 * grid), transitions found >= min_coverage_pct of those predicted,
 * runner-up margin >= min_margin, residual <= max_resid. */

/* Detect the tape in one profile.
 * profile: n samples; work: plim_det_work_bytes(n) bytes, any alignment
 * of 4 bytes or better. Always fills *res (status says why not valid).
 * Returns PLIM_OK, or for bad input PLIM_E_NULL, PLIM_E_LENGTH (n outside
 * 128..4096), PLIM_E_WORKSPACE, PLIM_E_CONFIG, PLIM_E_FLAT (constant
 * profile), PLIM_E_SATURATED (a tenth or more of the samples at a
 * full-scale value 2^k-1, k = 8..16). */
int plim_det_run(const plim_det_config_t *cfg, const uint16_t *profile,
                 uint32_t n, void *work, size_t work_bytes,
                 plim_det_result_t *res);

/* --- Tracking: decoding against a prior ------------------------------- */

/* What the motion allows for one profile (tracking): the tape coordinate
 * under the reference point lies in [lo_q16, hi_q16] (bits Q16, 0 <= lo <= hi
 * < period·2^16 after the caller's wrap handling: the caller never passes a
 * range that wraps; a range wider than the period means "anywhere"), read
 * in direction `reverse`. ppb_q16: the last reading's pixels per bit at the
 * reference point (0 unknown), a hint for the grid. */
typedef struct plim_det_prior {
    int64_t lo_q16, hi_q16;
    uint32_t ppb_q16;
    uint8_t reverse;
} plim_det_prior_t;

/* As plim_det_run(), but the decode considers only the offsets whose
 * reading falls in the prior's range, in its direction, and the
 * false-reading bound counts those candidates instead of 2(2^M-1).
 * prior == NULL: exactly plim_det_run() (same readings, bit for bit).
 *
 * The candidates are the offsets K of the first cell in view whose reading
 * on the bit grid lies within half a bit of [lo, hi] (about hi - lo + 1 of
 * them): each is checked against every bit in view, the one with the fewest
 * disagreements wins, the best other one is the runner-up. A valid reading
 * passes the rules of plim_det_run() with the bound counting res->candidates
 * offsets, and lies in [lo, hi]; a view of the tape elsewhere comes out
 * PLIM_DET_NOT_FOUND. A range of a period or more, or of more than
 * PLIM_DET_WINDOW_SCAN offsets, is decoded by the lookup of plim_det_run()
 * in the prior's direction, keeping only offsets inside the range
 * (candidates: the range's offsets, at most 2^M - 1).
 * ppb_q16, when not 0, replaces the grid's pitch search: it must lie in
 * 1..64 px (Q16). Errors: as plim_det_run(), and PLIM_E_CONFIG for a prior
 * out of range (lo < 0, hi < lo, hi at or past the period without covering
 * it, reverse not 0 or 1, ppb_q16 outside 0 or 1..64 px). */
#define PLIM_DET_WINDOW_SCAN 1024u
int plim_det_run_prior(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                       const uint16_t *profile, uint32_t n, void *work, size_t work_bytes,
                       plim_det_result_t *res);

/* --- The view behind a result (diagnostics) ---------------------------- */

/* What the detector found in a profile, for a reader to see: the
 * transitions, the bit cells of the grid with their values, the grid and
 * the offset decoded. The caller gives the arrays and their capacities;
 * plim_det_run_view() fills the counts (at most the capacities: the rest
 * is left out) and the fields below them. Coordinates are sensor
 * coordinates (docs/conventions.md section 3), px Q16. */
#define PLIM_DET_EDGE_DROPPED 1u /* left out of the final fit (outlier, spurious) */
#define PLIM_DET_EDGE_RISING 2u  /* dark to bright with the sample index */
#define PLIM_DET_CELL_BLACK 1u   /* the bit read: 1 (black) */
#define PLIM_DET_CELL_ERASED 2u  /* grey: left out of the evidence */
#define PLIM_DET_CELL_ERROR 4u   /* not erased, and not the sequence's bit at the offset */
#define PLIM_DET_CELL_EXPECT 8u  /* the sequence's bit at the offset (decoded only) */
typedef struct plim_det_view {
    int32_t *edge_q16;    /* caller's: transitions, px Q16, in order */
    uint8_t *edge_flags;  /* caller's: PLIM_DET_EDGE_* per transition */
    uint32_t max_edges;   /* capacity of both */
    int32_t *cell_q16;    /* caller's: cell boundaries, px Q16: cell j spans
                           * [cell_q16[j], cell_q16[j + 1]) (max_cells + 1 entries) */
    uint8_t *cell_flags;  /* caller's: PLIM_DET_CELL_* per cell (max_cells entries) */
    uint32_t max_cells;
    uint32_t edges;       /* transitions written: those re-located on the decoded
                           * sequence when an offset was refined, else those the
                           * edge stage found */
    uint32_t cells;       /* cells written (0: no grid) */
    int32_t gfirst;       /* grid index of the first cell */
    int64_t g_ref_q16;    /* grid coordinate at the reference point N/2, bits Q16 */
    uint8_t decoded;      /* 1: an offset was decoded (k_first, reverse) */
    uint8_t reverse;      /* the decoded direction */
    uint32_t k_first;     /* the tape bit of the first cell at that offset */
} plim_det_view_t;

/* As plim_det_run_prior() (the same result, bit for bit), and the view
 * behind the result it returns: the look (derivative width, pitch) whose
 * result is kept, its grid, bits and offset. Errors as plim_det_run_prior(),
 * PLIM_E_NULL for view == NULL. The arrays must not overlap the workspace. */
int plim_det_run_view(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                      const uint16_t *profile, uint32_t n, void *work, size_t work_bytes,
                      plim_det_result_t *res, plim_det_view_t *view);

/* --- Tracking: the fast path from the last reading's grid ------------- */

/* The grid of a reading (its fitted model of the bit grid across the view,
 * the tape coordinate it gives, the profile's length), kept by the caller
 * from one frame to the next: opaque, PLIM_DET_GRID_BYTES bytes, no pointers
 * (it may be copied). */
#define PLIM_DET_GRID_BYTES 320u
typedef struct plim_det_grid {
    uint64_t opaque[PLIM_DET_GRID_BYTES / 8u];
} plim_det_grid_t;

/* As plim_det_run_prior() (same readings, bit for bit); a valid reading's
 * grid into *grid (grid may be NULL; not valid, or valid from a part of
 * the view only (a tracked view beside a stretch that is not the track's,
 * docs/detector.md "A part of the view"), whose grid models that part
 * alone: *grid is left as it was). */
int plim_det_run_grid(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                      const uint16_t *profile, uint32_t n, void *work, size_t work_bytes,
                      plim_det_result_t *res, plim_det_grid_t *grid);

/* A tracked frame from the last reading's grid `last` (docs/tracking.md,
 * "The fast path"): no edge scan, no pitch search, no grid from edges. The
 * grid is last's moved so that it reads pred_q16 (the tape coordinate the
 * motion predicts under the reference point, bits Q16 in [0, period)); the
 * bits are read on it, decoded against the prior's window (its direction
 * must be last's), the transitions the decoded offset predicts located
 * within half a bit of where the grid puts them, and the grid refitted to
 * them as last's model plus a line (an offset and a scale) and the ink
 * spread. The reading passes every rule of plim_det_run_prior() with the
 * bound over the window, 2^-DET_RETRY_LOG2 (1/16) stricter (it is one more
 * decode of the view), and lies in the prior's range; any check that
 * fails (no grid, another length or direction, the grid not rising across
 * the view, too few transitions, a grid that moved and reads other bits)
 * gives a reading that is not valid, for the caller to fall back to
 * plim_det_run_grid(). Valid: *next is its grid, or last's when the
 * reading is from a part of the view (next may be last; not valid: *next
 * is left as it was). Bounded
 * time: one pass over the cells and one over the transitions. Errors: as
 * plim_det_run_prior(); PLIM_E_NULL for a NULL last. */
int plim_det_run_fast(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                      const plim_det_grid_t *last, int64_t pred_q16, const uint16_t *profile,
                      uint32_t n, void *work, size_t work_bytes, plim_det_result_t *res,
                      plim_det_grid_t *next);

/* --- Frames: the line profile along the tape in a camera frame -------- */

/* docs/conventions.md section 3: a W x H frame, pixel (x, y) covers [x, x+1) x [y, y+1),
 * the tape along the rows within +-3 degrees and anywhere in height, the
 * reference point at the frame centre (W/2, H/2). */
#define PLIM_FRAME_MIN_ROWS 8u
#define PLIM_FRAME_STRIPS 16u /* column strips in which the band is found */

typedef struct plim_frame_info {
    int32_t tan_q16;     /* slope of the tape's centre line, dy/dx, Q16 (> 0: falls to the right) */
    int32_t lateral_q16; /* centre line's signed distance from the reference point, px Q16
                          * (> 0: on the larger-y side), measured vertically (cos 3 deg = 0.9986) */
    int32_t foot_q16;    /* where the foot of the perpendicular from the reference point falls
                          * in the profile, relative to its centre N/2, px Q16 */
    uint32_t rows;       /* rows of the band summed across the tape */
    uint32_t shift;      /* the sum was shifted right by this many bits to fit 16 */
} plim_frame_info_t;

/* Workspace bytes for a frame of h rows: one uint32_t score per row. */
size_t plim_frame_work_bytes(uint32_t h);

/* The line profile of a frame (w samples, one per column, docs/conventions.md section 3):
 * find the band in each of PLIM_FRAME_STRIPS column strips (rows whose
 * horizontal contrast is at least half the strongest), fit its centre line
 * across the strips (angle and lateral offset), then sum the band's inner
 * rows across the tape, following the bars: each row at perpendicular
 * offset v from the centre line is read v*tan(angle) columns aside (linear
 * interpolation). Scores count above the quietest row of the strip. Feed the profile to plim_det_run(); the reading at the
 * profile's centre N/2 then moves by info->foot_q16 pixels to the foot.
 * pixels: h rows of w samples, bytes_per_px 1 (uint8) or 2 (uint16, then
 * pixels and stride 2-byte aligned), row stride in bytes. Errors: PLIM_E_NULL, PLIM_E_LENGTH (w outside 128..4096
 * or h < PLIM_FRAME_MIN_ROWS), PLIM_E_WORKSPACE, PLIM_E_CONFIG
 * (bytes_per_px), PLIM_E_FLAT (no band found). */
int plim_frame_profile(const void *pixels, uint32_t bytes_per_px, uint32_t w, uint32_t h,
                       size_t stride, uint16_t *profile, void *work, size_t work_bytes,
                       plim_frame_info_t *info);

/* --- Marker mode (the report's original use, sections 3.4-3.6) ---------- */

/* One loaded marker pattern: a polynomial of families 7..10 (or any degree). */
typedef struct plim_marker_pattern {
    uint32_t degree; /* M */
    uint32_t poly;   /* generating polynomial word */
    uint32_t id;     /* its ID, reported back */
} plim_marker_pattern_t;

typedef struct plim_marker_config {
    const plim_marker_pattern_t *patterns; /* loaded patterns (any subset of IDs) */
    uint32_t count;                        /* how many, 1..256 */
    /* Fewest consecutive bits satisfying one polynomial for a detection
     * (the report's len_check). 0 selects the default M + 20 per pattern (27
     * for family 7, as in the report). The report's bound on a false
     * detection per profile is count * (2^M - 1) / 2^len_check. */
    uint32_t len_check;
} plim_marker_config_t;

typedef struct plim_marker {
    uint32_t id;         /* pattern ID as loaded */
    uint32_t degree;
    uint8_t reverse;     /* read against the pattern's direction */
    uint32_t first;      /* first sample covered by the satisfied run */
    uint32_t last;       /* last sample covered */
    uint32_t bits;       /* length of the run, bits */
    uint32_t ppb_q16;    /* pixels per bit at the run's centre, Q16 */
} plim_marker_t;

/* Find the loaded markers in one profile: every maximal run of at least
 * len_check bits that satisfies one pattern's recurrence (runs holding M
 * zeros in a row are split there: no m-sequence has them). A run read
 * reversed satisfies the reciprocal polynomial; it is reported as reversed
 * unless that reciprocal is itself loaded (then as that pattern, forward).
 * Writes up to max_out markers, sets *found to the number written.
 * Same workspace and bad-input errors as plim_det_run(). */
int plim_det_markers(const plim_marker_config_t *cfg, const uint16_t *profile,
                     uint32_t n, void *work, size_t work_bytes,
                     plim_marker_t *out, uint32_t max_out, uint32_t *found);

#ifdef __cplusplus
}
#endif

#endif /* PLIM_DETECT_H */
