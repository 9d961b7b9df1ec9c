/*
 * det_internal.h - state shared by the detector stages (private).
 *
 * Units and formats used throughout:
 *  - sensor coordinate u: pixels, Q16 (u = 0 is the left end of sample 0,
 *    the centre of sample i is i + 0.5);
 *  - grid coordinate G: bits along the profile, Q16, increasing with u;
 *    integer G are bit boundaries, cell g spans [g, g+1);
 *  - profile levels: the input's own units (0..65535), in int32;
 *  - r: normalised position (u - N/2) / (N/2), Q16, |r| <= 1.
 */
#ifndef PLIM_DET_INTERNAL_H
#define PLIM_DET_INTERNAL_H

#include <stdint.h>

#include "plim/detect.h"
#include "plim_bits.h"

/* PLIM_ALWAYS_INLINE: a per-sample loop body that must be inlined (into each
 * width of DET_FOR_WIDTH, into the loop over cells of slicing) (GCC and Clang; elsewhere a plain inline). */
#if defined(__GNUC__)
#define PLIM_ALWAYS_INLINE inline __attribute__((always_inline))
#else
#define PLIM_ALWAYS_INLINE inline
#endif

/* DET_NOINLINE: a helper kept out of its callers, where the Cortex-M7 image
 * is smaller with it called than with -Os's copies of it in them (GCC and
 * Clang; elsewhere a plain function). */
#if defined(__GNUC__)
#define DET_NOINLINE __attribute__((noinline))
#else
#define DET_NOINLINE
#endif

#define Q16 65536
#define Q16_HALF 32768

/* A bit whose level lies closer to the threshold than this fraction of
 * the local half-contrast (confidence below DET_ERASE_CONF of 255) is an
 * erasure: grey, as under dirt, or lost in noise. */
#define DET_ERASE_CONF 96u

/* The erasure rule as a reach: for a contrast k (0 .. 65535, profile
 * units), the largest distance d from the threshold that is still erased,
 * 510 d / k below DET_ERASE_CONF, that is 510 d < C k, d <= (C k - 1) / 510
 * for k >= 1; every level for k == 0 (65535). A level v is then erased
 * when |v - t| <= reach, (v - t + reach) <= 2 reach as unsigned. */
static inline int32_t det_erase_reach(int32_t k)
{
    return k > 0 ? ((int32_t)DET_ERASE_CONF * k - 1) / 510 : 65535;
}

/* edge flags */
#define DET_EDGE_DROP 1u     /* not used by the grid (spurious or outlier) */
#define DET_EDGE_WEAK 2u     /* spacing to its neighbour far from whole bits */
#define DET_EDGE_ASIDE 8u    /* off the model for the moment (grid.c) */

#define DET_FIT_TERMS 6 /* up to degree 5 */

/* Polynomial model G(r) of the grid coordinate, fitted by least squares in
 * the Chebyshev basis T_k(x) over the samples' own interval of r (grid.c,
 * fit_samples()) and kept as the power series m in r that det_fit_eval()
 * evaluates. Internally Q24 (grid.c); det_fit_eval() takes and returns Q16. */
typedef struct det_fit {
    uint32_t terms;   /* 1..DET_FIT_TERMS (degree + 1) */
    int32_t half;     /* N/2, pixels */
    int64_t c[DET_FIT_TERMS];     /* Chebyshev coefficients, Q24 bits per unit T_k(x) */
    int64_t m[DET_FIT_TERMS];     /* the same model as a power series in r, Q24 */
    int64_t rms_q16;  /* RMS residual of the fit, bits Q16 */
    uint32_t used;    /* edges in the fit */
    int64_t lev0;     /* leverage of r = 0, T(x0)^T A^-1 T(x0) with A the normal matrix
                       * of the edges, Q24: the variance of G(0) is lev0 times that of
                       * one edge */
} det_fit_t;

/* The offsets a tracked decode considers (decode.c, det_window()): K of
 * cell gfirst in k0, k0 + 1, ..., k0 + count - 1 (modulo the period), read in
 * direction reverse. count == period: every offset of that direction. */
typedef struct det_window {
    uint32_t reverse;
    uint32_t k0;
    uint32_t count;
} det_window_t;

/* Every decode after the first one of a view (a later round on bits read
 * again, any decode of a second look, the tracked pipeline after the fast
 * path) is another chance of a false reading, and must reach a bound
 * 2^DET_RETRY_LOG2 times smaller (detect.c, fast.c). A view gets at most 12
 * decodes in plim_det_run_prior() (4 looks, a part of the view the last,
 * of up to 3 rounds): with 4 here, the chance of a false reading stays
 * below (1 + 11/16) 2^max_false_log2. */
#define DET_RETRY_LOG2 4

/* A part of the view (detect.c, det_choose_part(), for the full pipeline and the fast path):
 * tracked, windows of at most DET_PART_WINDOW offsets; a part ends
 * DET_PART_GUARD cells before a disagreeing cell (the other thing's cells
 * agree by chance, half of them); of the parts, the one of most cells used
 * less DET_PART_ERR_COST per disagreement */
#define DET_PART_WINDOW 64u
#define DET_PART_GUARD 6u
#define DET_PART_ERR_COST 6u

/* The grid of a valid reading, kept for the next frame's fast path (fast.c;
 * the storage of plim_det_grid_t): tape coordinate T(r) = base + s G(r),
 * s = +1 forward, -1 reverse, with G(r) = F(r) + a + b r, F the reading's
 * fitted model (fit), a and b the line the fast path added to it. */
typedef struct det_grid_state {
    uint32_t valid;  /* 1: the rest holds a grid */
    uint32_t n;      /* samples of the profile it was read on */
    uint32_t reverse;
    int64_t base;    /* whole bits, in [0, period) */
    int64_t a_q16;   /* bits Q16, |a| <= 1/2 bit after each reading */
    int64_t b_q16;   /* bits Q16 per unit r */
    uint32_t seq_known, seq_k, seq_state; /* a state of the sequence at tape bit seq_k */
    uint64_t base_var_q32; /* the variance of G(0) of the reading F came from, bits^2 Q32 */
    det_fit_t fit;
} det_grid_state_t;

typedef struct det_ctx {
    const plim_det_config_t *cfg; /* position mode only (NULL for markers) */
    const plim_det_prior_t *prior; /* tracking: the prior (NULL: cold) */
    const det_window_t *win;      /* det_decode(): only offsets in it (NULL: all) */
    uint32_t fit_terms;           /* terms of the grid model, 2..DET_FIT_TERMS */
    const uint16_t *p;
    uint32_t n;
    int64_t inv_half;  /* 2^32 / (N/2), for det_r_of_u() */
    /* conditioning */
    uint32_t vmin, vmax;
    uint32_t dw;       /* derivative half-width, samples, 1..DET_MAX_WIDTH */
    int32_t thr;       /* edge threshold on the derivative */
    uint32_t ashift;   /* derivative >> ashift fits int8 */
    /* edges */
    uint32_t ne, max_edges;
    int32_t *epos;     /* Q16 sensor coordinate */
    int8_t *eamp;      /* derivative peak >> ashift (|.| <= 127); > 0: dark to bright */
    int16_t *egi;      /* grid index: the bit boundary this edge lies on */
    uint8_t *eflag;
    /* grid */
    int32_t ppb0_q16;  /* coarse pixels per bit */
    int32_t force_ppb_q16; /* 0, or the coarse pitch to start from (a retry), Q16 px */
    int32_t hint_ppb_q16;  /* 0, or the prior's pitch: det_front()'s grids start from it */
    uint32_t grid_failed;  /* bit w: det_front()'s grid at derivative half-width w failed */
    det_fit_t fit;
    int32_t gfirst;    /* first whole cell in view (grid index) */
    uint32_t ncells, max_cells;
    uint16_t *level;   /* mean level of each cell's central half */
    uint32_t *bits;    /* packed, bit j = cell gfirst + j, 1 = black */
    uint32_t *erased;  /* packed, 1 = bit not trusted (grey level): left out of counts */
    uint32_t nerased;
    /* a part of the view (detect.c, det_choose_part()): part_hi != 0 reads
     * the cells outside [part_lo, part_hi) as erased (det_slice()), nexcl
     * of them erased that way only; part_choices, the parts it was chosen
     * from (the bound counts them); part_hi == 0: the whole view. The fast
     * path (fast.c) counts in nexcl every cell it leaves out (a part's
     * outside and its blanks), erased before or not: not the view's bits */
    uint32_t part_lo, part_hi, nexcl, part_choices;
    /* det_back() may read a part: DET_PART_READ (run(): the last look of a
     * view), or only see whether it would (DET_PART_PROBE, the first look:
     * part_seen) */
    uint32_t part_try, part_seen;
    uint32_t expected; /* transitions the decoded sequence predicts in view */
    /* det_back(): the last offset decoded (tape bit of cell gfirst, direction),
     * for plim_det_run_view() */
    uint32_t dec_k, dec_reverse, have_dec;
    /* the grid of a valid reading goes here (NULL: nowhere); the fast path's
     * line added to c->fit (0 for the full pipeline), bits Q16 and bits Q16
     * per unit r */
    det_grid_state_t *grid_out;
    int64_t add_a_q16, add_b_q16;
    /* a state of the sequence known at tape bit seq_k (seq_known != 0):
     * det_decode_window() steps from it instead of jumping there, and
     * leaves the state at its own start there */
    uint32_t seq_known, seq_k, seq_state;
    /* det_decode_window() writes the winner's predicted bits here (like
     * c->bits) when not NULL */
    uint32_t *pred_out;
    /* sigma: var_extra_q32 (bits^2 Q32) added to the fit's variance of G(0)
     * (the fast path: the error its last full reading's shape carries);
     * base_var_q32, that reading's own variance (UINT64_MAX: this is a full
     * reading, its fit's) */
    uint64_t var_extra_q32, base_var_q32;
    /* the grid model det_grid_keep() keeps (NULL: c->fit) */
    const det_fit_t *keep_fit;
} det_ctx_t;

/* Bit j of a packed bit array (always inlined: -Os otherwise keeps a copy
 * in each object that calls it, and calls it for a shift and a mask) */
static PLIM_ALWAYS_INLINE uint32_t det_bit(const uint32_t *bits, uint32_t j)
{
    return (bits[j >> 5] >> (j & 31u)) & 1u;
}

/* floor(num / den) for den > 0 and a quotient below 2^16 (num < den 2^16:
 * a mean of profile levels over an interval), by 32-bit divisions where
 * den < 2^24: num = a 2^k + low with k = 32 - bits(den), a = q1 den + r1,
 * so the quotient is q1 2^k + (r1 2^k + low) / den, each dividend below
 * 2^32. The same value as the 64-bit division, without a library call on
 * a core that divides 32 bits only. */
static inline uint32_t det_div_mean(uint64_t num, uint32_t den)
{
    if ((num >> 32) == 0u)
        return (uint32_t)num / den;
    const uint32_t bits = plim_msb64(den) + 1u; /* den < 2^bits */
    if (bits > 24u)
        return (uint32_t)(num / den);
    const uint32_t k = 32u - bits;
    const uint32_t a = (uint32_t)(num >> k); /* < den 2^(16 - k) <= 2^32 */
    const uint32_t q1 = a / den, r1 = a % den;
    const uint32_t b = (r1 << k) | ((uint32_t)num & ((1u << k) - 1u));
    return (q1 << k) + b / den;
}

/* The integral of the profile over [a, b) (Q16 sensor coordinates, inside
 * the profile), profile units times Q16 pixels: below 2^16 * 2^28. Inline
 * for the cells of slicing and of the fast path; det_integral() (slice.c)
 * is the same for the others. */
static PLIM_ALWAYS_INLINE int64_t det_integral_in(const det_ctx_t *c, int32_t a, int32_t b)
{
    if (b <= a)
        return 0;
    const int32_t ia = a >> 16, ib = (b - 1) >> 16; /* first and last sample touched */
    if (ia == ib)
        return (int64_t)c->p[ia] * (b - a);
    /* the partial first and last samples, and the whole ones between */
    int64_t acc = (int64_t)c->p[ia] * ((ia + 1) * Q16 - a) +
                  (int64_t)c->p[ib] * (b - ib * Q16);
    uint32_t whole = 0; /* at most 4096 samples of 65535: below 2^28 */
    for (int32_t i = ia + 1; i < ib; i++)
        whole += c->p[i];
    return acc + (int64_t)whole * Q16;
}

/* Mean of the profile over [a, b) (Q16 sensor coordinates, clipped to the
 * profile; an empty range: the sample at a), profile units. */
static inline uint32_t det_mean_over(const det_ctx_t *c, int32_t a, int32_t b)
{
    const int32_t lim = (int32_t)(c->n * (uint32_t)Q16);
    if (a < 0)
        a = 0;
    if (b > lim)
        b = lim;
    if (b <= a) {
        int32_t i = a >> 16;
        if (i >= (int32_t)c->n)
            i = (int32_t)c->n - 1;
        return c->p[i];
    }
    return det_div_mean((uint64_t)det_integral_in(c, a, b), (uint32_t)(b - a));
}

/* num / den (C's truncation) by a 32-bit division when num fits int32
 * (den != 0, |den| < 2^31): the same value as the 64-bit one. */
static inline int64_t det_div_s(int64_t num, int32_t den)
{
    if (num > INT32_MIN && num <= INT32_MAX)
        return (int32_t)num / den;
    return num / den;
}

/* Whether the residual r = sp - mp of a spacing sp (Q16 px, below 2^28)
 * about mp (m bits at pitch p, below 2^27; 2^9 <= p < 2^24, refine_pitch())
 * lies within a quarter bit: -p < 4 r < p, that is 0 <= 4 r + p - 1 <
 * 2 p - 1. Then -2^29 < 4 r < 2^30, so the test on that value mod 2^32
 * (unsigned) is the signed one. */
static inline uint32_t det_within_quarter(uint32_t sp, uint32_t mp, uint32_t p)
{
    return 4u * (sp - mp) + p - 1u < 2u * p - 1u;
}

/* detect.c: validation, workspace and stages up to the bits */
int det_front(det_ctx_t *c, const uint16_t *profile, uint32_t n, void *work,
              size_t work_bytes, int *status);
void det_clear(plim_det_result_t *res, int status);
int det_config_ok(const plim_det_config_t *cfg);
int det_prior_ok(const plim_det_prior_t *p, uint32_t period);
void det_layout(det_ctx_t *c, void *work);
/* A context's defaults for a decode with cfg (NULL: markers) against prior
 * (NULL: cold), a valid reading's grid kept in grid_out (NULL: nowhere);
 * then det_ctx_view() for the profile of n samples and its workspace (the
 * pitch hint c->hint_ppb_q16 set before it). */
void det_ctx_init(det_ctx_t *c, const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                  det_grid_state_t *grid_out);
void det_ctx_view(det_ctx_t *c, const uint16_t *profile, uint32_t n, void *work);
/* sigma of a reading (detect.c), with A = a_q8 / 256: a full reading's,
 * or the fast path's line's */
#define DET_SIGMA_A_FAST_Q8 174u /* A = 0.68 */
#define DET_SIGMA_A_FULL_Q8 170u /* A = 0.664 */
uint32_t det_sigma_q16(const det_fit_t *f, uint32_t errors, uint32_t bits, uint32_t ppb_q16,
                       uint64_t extra_q32, uint32_t a_q8);
struct det_decode;
/* 1: decode d of the whole view fails the error limit or the bound over
 * cands offsets (DET_RETRY_LOG2 stricter with retry: a later decode) */
int det_whole_fails(const det_ctx_t *c, const plim_det_config_t *cfg, const struct det_decode *d,
                    uint32_t cands, int retry);

/* A part of the view for a view no offset reads whole (detect.c): a
 * prefix or suffix of the cells ending DET_PART_GUARD before a cell that
 * disagrees with d; with hold_ref, holding the reference point inside.
 * Returns 1 with c->part_lo, part_hi and part_choices set. */
int det_choose_part(det_ctx_t *c, const plim_det_config_t *cfg, const struct det_decode *d,
                    int hold_ref);

/* The fast path's line (fast.c): a + b r least squares through the
 * transitions c->epos (y, bits Q16) at c->egi (r, Q14) not dropped, y
 * corrected by the ink spread e (rising +e, falling -e); with fix_b, a
 * alone and *b kept. The leverage of r = 0 into *lev_q24 (Q24): the free
 * line's either way. 0 when fewer than 8 transitions or no spread in r. */
int det_fast_line(const det_ctx_t *c, int64_t e, int64_t *a, int64_t *b, uint32_t *used,
                  int64_t *lev_q24, int fix_b);

void det_finish(det_ctx_t *c, const plim_det_config_t *cfg, const struct det_decode *d,
                int64_t gref, uint32_t ppb, uint32_t cands, int retry, plim_det_result_t *res);
/* fast.c: the grid of the reading det_finish() made valid into c->grid_out */
void det_grid_keep(det_ctx_t *c, const struct det_decode *d);
/* condition.c */
int det_condition(det_ctx_t *c);
/* g(i) at half-width w (samples). The per-sample loops call it through
 * DET_FOR_WIDTH with w a constant, so that it unrolls (always inlined: at
 * -Os GCC would call it for every sample). */
static PLIM_ALWAYS_INLINE int32_t det_deriv_w(const uint16_t *p, uint32_t i, uint32_t w)
{
    int32_t g = (int32_t)p[i + 1u] - (int32_t)p[i - 1u];
    for (uint32_t k = 2; k <= w; k++)
        g += (int32_t)p[i + k] - (int32_t)p[i - k];
    return g;
}
static inline int32_t det_deriv(const det_ctx_t *c, uint32_t i)
{
    return det_deriv_w(c->p, i, c->dw);
}
/* call(args..., w) with w = c->dw as a constant. The widths are 1..3
 * (det_front() and grid_pass() in detect.c set c->dw, nothing else does),
 * so there is no copy of the loop for a variable width (424 bytes of flash
 * on the Cortex-M7). */
#define DET_MAX_WIDTH 3u
#define DET_FOR_WIDTH(dw, call, ...)        \
    do {                                    \
        switch (dw) {                       \
        case 1: call(__VA_ARGS__, 1u); break; \
        case 2: call(__VA_ARGS__, 2u); break; \
        default: call(__VA_ARGS__, DET_MAX_WIDTH); break; \
        }                                   \
    } while (0)
/* edges.c */
int det_find_edges(det_ctx_t *c);
/* grid.c */
int det_grid(det_ctx_t *c);
/* The grid of a part of the view (c->part_lo, part_hi: detect.c,
 * choose_part()) from the edges on its boundaries alone, by the view's
 * grid c->fit; gfirst and ncells stay. PLIM_DET_OK, or not_found when
 * fewer than 6 edges fit. */
int det_grid_part(det_ctx_t *c);
int det_fit_edges(det_fit_t *f, uint32_t terms, int32_t half, int32_t u0_q16,
                  const int32_t *pos, const int16_t *gi, const uint8_t *flag,
                  uint32_t ne);
/* det_fit_edges() in two steps, for a fit that a refit may replace before
 * its RMS residual is read: the model (f->rms_q16 left as it was), then the
 * residual over the same edges, unchanged since. */
int det_fit_model(det_fit_t *f, uint32_t terms, int32_t half, int32_t u0_q16,
                  const int32_t *pos, const int16_t *gi, const uint8_t *flag,
                  uint32_t ne);
void det_fit_rms(det_fit_t *f, int32_t u0_q16, const int32_t *pos, const int16_t *gi,
                 const uint8_t *flag, uint32_t ne);
int64_t det_fit_eval(const det_fit_t *f, int32_t r_q16, int64_t *deriv_q16);
int32_t det_r_of_u(const det_ctx_t *c, int32_t u_q16);
uint64_t det_isqrt64(uint64_t v);
/* The variance of G(0) from the fit, bits^2 Q32: the edges' residual
 * variance with its degrees of freedom, SS / (used - terms), times lev0. */
uint64_t det_fit_var0_q32(const det_fit_t *f);
/* A cursor that finds u where G reaches increasing values of g, walking
 * the view once in blocks of DET_CURSOR_STEP pixels: G is evaluated exactly
 * at the block ends and taken as linear inside (the model's curvature over
 * 8 pixels is below 1e-4 bit), so each answer costs a multiplication and
 * each block one division. */
#define DET_CURSOR_STEP 8
typedef struct det_cursor {
    int32_t base;   /* first sample boundary of the block */
    int32_t e0, e1; /* exact G at base and base + DET_CURSOR_STEP, Q16 */
    int64_t inv;    /* DET_CURSOR_STEP pixels / (e1 - e0), Q32 */
    int64_t rp;     /* (u - N/2) inv_half at the next block's end (u Q16 px): r there, Q48 */
    int64_t rstep;  /* rp's step from a block end to the next, DET_CURSOR_STEP px inv_half */
} det_cursor_t;
void det_cursor_init(const det_ctx_t *c, det_cursor_t *k);
int32_t det_cursor_u(const det_ctx_t *c, det_cursor_t *k, int32_t g_q16);
/* u (Q16 px) for g in [e0, e1), inside the current block: d = g - e0 is
 * below e1 - e0, so d * inv < 2^51 and (d * inv) >> 32, below 2^19, is d
 * times the high word of inv plus the high word of d times its low word. */
static PLIM_ALWAYS_INLINE int32_t det_cursor_in_block(const det_cursor_t *k, int32_t g_q16)
{
    const uint32_t d = (uint32_t)g_q16 - (uint32_t)k->e0;
    const uint32_t lo = (uint32_t)k->inv, hi = (uint32_t)((uint64_t)k->inv >> 32);
    const uint32_t du = (uint32_t)(((uint64_t)d * lo) >> 32) + d * hi;
    return k->base * Q16 + (int32_t)du;
}
/* det_cursor_u() with its common case inline (g in the current block). */
static PLIM_ALWAYS_INLINE int32_t det_cursor_u_in(const det_ctx_t *c, det_cursor_t *k, int32_t g_q16)
{
    if (g_q16 < k->e1 && g_q16 >= k->e0)
        return det_cursor_in_block(k, g_q16);
    return det_cursor_u(c, k, g_q16);
}

/* slice.c */
int det_slice(det_ctx_t *c);
int64_t det_integral(const det_ctx_t *c, int32_t a, int32_t b);
/* decode.c */
typedef struct det_decode {
    uint32_t reverse;
    uint32_t k;        /* tape bit of cell gfirst */
    uint32_t errors;
    uint32_t runner_up; /* errors of the best other offset */
    uint32_t votes;
    uint32_t has_w0;   /* 1: w0 holds the window at cell 0 (det_predict() needs no jump) */
    uint32_t w0;
} det_decode_t;
int det_decode(det_ctx_t *c, det_decode_t *d);
/* The entries of kd[0 .. n - 1] (n < 256) whose value occurs again later,
 * each value once by its first entry, into out (entry indices) in
 * increasing order of value; returns how many (at most n / 2). */
uint32_t det_twice(const uint32_t *kd, uint32_t n, uint8_t *out);
void det_window(const det_ctx_t *c, const plim_det_prior_t *prior, det_window_t *w);
/* det_window() for a grid whose G(0) is g0_q16 (bits Q16) */
void det_window_at(const det_ctx_t *c, const plim_det_prior_t *prior, int64_t g0_q16,
                   det_window_t *w);
int det_decode_window(det_ctx_t *c, const det_window_t *w, det_decode_t *d);
void det_predict(const plim_seq_t *s, const det_decode_t *d, uint32_t ncells,
                 uint32_t *out);
/* view.c: what the view behind a result holds, from the context */
void det_view_record(const det_ctx_t *c, int have_grid, plim_det_view_t *v);
/* refine.c */
int det_refine(det_ctx_t *c, const det_decode_t *d, int64_t *g_ref_q16,
               uint32_t *ppb_q16);
/* The transitions one decoded offset predicts, located one by one (the
 * first half of det_refine(), shared with the fast path, fast.c): the
 * predicted bits, the clean cells of each colour (inside runs of three or
 * more) and a walk over them for the full levels, boundaries in increasing
 * order. */
#define DET_VIEW_WORDS ((PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES) + 31u) / 32u)
typedef struct det_near_clean {
    const uint32_t *clean;
    int32_t l1, l2;
    uint32_t r1, r2;
} det_near_clean_t;
typedef struct det_locate {
    uint32_t pred[DET_VIEW_WORDS];     /* the sequence at the decoded offset, like c->bits */
    uint32_t clean[2][DET_VIEW_WORDS]; /* clean cells of colour 0 and 1 */
    det_near_clean_t near[2];
    int32_t half_bit;                  /* the search reaches this far either side, px Q16 */
} det_locate_t;
void det_locate_init(const det_ctx_t *c, const det_decode_t *d, int32_t half_bit_q16,
                     det_locate_t *l);
/* The same from the predicted bits already known (pred, like c->bits). */
void det_locate_init_pred(const det_ctx_t *c, const uint32_t *pred, int32_t half_bit_q16,
                          det_locate_t *l);
/* The boundaries det_refine() locates, bit j for boundary j (between
 * cells j-1 and j, 1 <= j < ncells), packed like c->bits: a transition of
 * pred whose two cells were read as predicted, not erased and not inside a
 * cluster of cells read the other colour (det_cluster_mask()). */
void det_wanted_mask(const det_ctx_t *c, const uint32_t *pred, uint32_t *out);
/* The cells (packed like c->bits) in a cluster of cells read the other
 * colour than pred says (erased ones do not count): each such cell, and
 * the cells between two of them at most DET_CLUSTER_GAP (refine.c) apart.
 * det_refine() locates no transition next to one of these. */
void det_cluster_mask(const det_ctx_t *c, const uint32_t *pred, uint32_t *out);
/* Locate that transition near u (px Q16): the crossing of the two cells'
 * mid-level nearest u within half_bit (near == 0, det_refine()), or with
 * near != 0 the crossing searched outward from u, the first one found
 * (within a pixel of the nearest; the fast path); then the area estimate
 * over it. Returns 1 with *pos (px Q16), 0 when the profile shows no such
 * crossing. Boundaries j must come in increasing order (the full levels'
 * walk). */
int det_locate_edge_how(const det_ctx_t *c, det_locate_t *l, uint32_t j, int32_t u, int near,
                        int32_t *pos);

/* integrity.c */
int32_t det_log2_q16(uint64_t x);
/* log2 x (x >= 1), Q32, at most 2^-29 below the true value */
int64_t det_log2_q32(uint64_t x);
int32_t det_false_log2_q16(uint32_t degree, uint32_t bits, uint32_t errors);
int32_t det_false_log2_cand_q16(uint64_t candidates, uint32_t bits, uint32_t errors);

#endif /* PLIM_DET_INTERNAL_H */
