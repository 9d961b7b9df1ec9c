/*
 * fast.c - a tracked frame from the last reading's grid (docs/tracking.md,
 * "The fast path"; plim_det_run_fast() in plim/detect.h).
 *
 * The bit grid of a fixed mount does not change between frames: the tape
 * only moves under it, which adds a constant to the grid coordinate G. So a
 * tracked frame starts from the last reading's grid G(r) = F(r) + a + b r
 * (F its fitted model, a and b a line added since), moved by the motion's
 * prediction, instead of finding the transitions, the pitch and the grid
 * again:
 *
 *  1. the grid: G evaluated exactly every FAST_KNOT_PX pixels, linear in
 *     between (its curvature over 32 px is below 2e-3 bit, for where the
 *     cells are read and where a transition is searched; the fit below
 *     evaluates F exactly);
 *  2. the bits: each cell's mean level over its central half (as slice.c),
 *     against a threshold from the cell levels alone, the middle of the
 *     lowest and highest level within FAST_BLOCK_CELLS cells or more either
 *     side (every 24 cells of the sequence hold both colours: its runs are
 *     at most 16 long), never from the prediction, so that a wrong
 *     prediction cannot make the bits look like it;
 *  3. the decode against the window, as a tracked decode (decode.c; a
 *     window of more than PLIM_DET_WINDOW_SCAN offsets is left to the
 *     tracked pipeline);
 *  4. the transitions the decoded offset predicts (not next to a cell read
 *     otherwise, nor in a cluster of such cells: det_refine()'s rule),
 *     located within half a bit of where the grid puts them (refine.c,
 *     det_locate_edge_how());
 *  5. the fit: F kept, a and b least squares over those transitions, the
 *     ink spread taken out, outliers over 0.25 bit dropped, once;
 *  6. when the fit moved the grid by more than 0.05 bit, the bits read
 *     again on it and counted against the offset (detect.c, det_back());
 *  7. the validity rules of a tracked decode (det_finish()), with the bound
 *     DET_RETRY_LOG2 stricter: one more decode of the view.
 *
 * Units: u sensor px Q16, r Q16 (det_internal.h), G bits Q16, a bits Q16,
 * b bits Q16 per unit r, levels the profile's. No heap; the cells and
 * transitions use the caller's workspace, the stack holds the knots
 * (FAST_KNOTS_MAX int32) and the block levels.
 */
#include "det_internal.h"

_Static_assert(sizeof(det_grid_state_t) <= PLIM_DET_GRID_BYTES, "plim_det_grid_t too small");
_Static_assert(_Alignof(det_grid_state_t) <= _Alignof(plim_det_grid_t), "plim_det_grid_t alignment");

#define FAST_KNOT_PX 64
#define FAST_KNOTS_MAX (PLIM_DET_MAX_SAMPLES / FAST_KNOT_PX + 2)
#define FAST_BLOCK_CELLS 8u
/* the line is fitted through at most about this many transitions, evenly
 * over the view (two parameters: the variance of G(0) over N of them is
 * that of one over N, against about 3.5 over N for the full pipeline's
 * fifth-degree model over all of them) */
#define FAST_MAX_EDGES 16u
/* views of more cells are left to the tracked pipeline: over views of 500
 * to 1160 bits (slow_rate seed 6, fast_rate seed 5, drops seed 5 of the
 * benchmark) the line over the last full reading's model drifted by up to
 * 0.15 bit and its sigma did not cover it (a third of the readings within
 * 2 sigma); views of up to 257 bits read as the full pipeline's do */
#define FAST_MAX_CELLS 320u
/* the share of the last full reading's variance of G(0) a fast reading
 * carries, Q8 (224: 7/8). Chosen on trajectories seeds 301..306 (6 per
 * scenario, 500 frames), over the envelope within 2 / 3 sigma: 192
 * 96.63 / 99.50 %, 224 96.87 / 99.57 %, 256 97.08 / 99.62 %; the errors
 * are heavier-tailed than a Gaussian's, so a smaller share loses the 3
 * sigma goal before it centres the 2 sigma one (docs/tracking.md) */
#ifndef FAST_SIGMA_BASE_Q8
#define FAST_SIGMA_BASE_Q8 224u
#endif
/* a fit of the line needs at least this many transitions, and at least
 * FAST_MIN_KIND rising and as many falling ones for the ink spread: from
 * fewer, one transition a quarter bit off (a rising one among twelve
 * falling, at 2.6 px per bit) took the line 0.4 bit off with a sigma of
 * 0.005 bit (tests/integration/test_track_fast_path.py) */
#define FAST_MIN_EDGES 8u
#define FAST_MIN_KIND 3
/* the fit may move the predicted grid by at most this much anywhere in
 * view (|da| + |db|), bits Q16: 0.15 bit. A prediction half a bit off
 * reads the cells by each transition grey or either colour, which leaves
 * their transitions out of the coverage rule's count, and finds the others
 * half a bit away, where the outliers rule keeps one side only: a reading
 * a tenth of a bit off with a small residual (tests/firmware/test_track.c,
 * test_fast_half_bit_off; tests/integration/test_track_fast_path.py) */
#define FAST_MAX_MOVE_Q16 ((15 * Q16) / 100)

/* The grid being read: F plus the line a + b r, and its knots. */
typedef struct fast_grid {
    const det_fit_t *f;
    int64_t a, b;
    uint32_t nk;                   /* knots at u = k FAST_KNOT_PX px, the last at u = n */
    int32_t gk[FAST_KNOTS_MAX];    /* G there, bits Q16 */
    int32_t ik[FAST_KNOTS_MAX];    /* 1 / slope from knot k to k + 1: px per bit, Q24
                                    * (at most 48 px per bit, det_grid()'s limit: < 2^30) */
    uint32_t k;                    /* the walk of u_at(): its interval */
} fast_grid_t;

/* G at u (px Q16), with dG/dr (bits Q16 per unit r) when d != NULL. */
static inline int64_t grid_g(const det_ctx_t *c, const fast_grid_t *g, int32_t u_q16, int64_t *d)
{
    const int32_t r = det_r_of_u(c, u_q16);
    int64_t v = det_fit_eval(g->f, r, d) + g->a + ((g->b * r) >> 16);
    if (d != NULL)
        *d += g->b;
    return v;
}

static inline int32_t knot_u(const det_ctx_t *c, uint32_t k)
{
    const uint32_t u = k * (uint32_t)FAST_KNOT_PX;
    return (int32_t)((u < c->n ? u : c->n) * (uint32_t)Q16);
}

static inline void walk_set(fast_grid_t *g, uint32_t k)
{
    g->k = k;
}

/* The knots; 0 when G does not rise from knot to knot by at least 1/48 bit
 * per pixel (not a grid of this view: det_grid() takes 1.8..48 px per bit)
 * or leaves the range the cells' indices take (|G| < 2^14 bits). */
static int grid_setup(const det_ctx_t *c, fast_grid_t *g)
{
    g->nk = (c->n + FAST_KNOT_PX - 1u) / FAST_KNOT_PX + 1u;
    for (uint32_t k = 0; k < g->nk; k++) {
        const int64_t v = grid_g(c, g, knot_u(c, k), NULL);
        if (v > ((int64_t)1 << 30) || v < -((int64_t)1 << 30))
            return 0;
        g->gk[k] = (int32_t)v;
        if (k > 0u) {
            const int64_t du = (int64_t)knot_u(c, k) - knot_u(c, k - 1u); /* <= FAST_KNOT_PX px Q16 */
            const int64_t dg = (int64_t)g->gk[k] - g->gk[k - 1u];
            if (dg * 48 < du)
                return 0;
            g->ik[k - 1u] = (int32_t)((du << 24) / dg);
        }
    }
    g->k = 0;
    return 1;
}

/* u (px Q16) where G reaches gq (bits Q16), gq not below the last call's
 * since walk_set(g, 0): linear between the knots, extrapolated by at most
 * 2 bits beyond the ends (the cells 60 % in view). |d| < 2^22, ik < 2^30:
 * the product stays below 2^52. */
static inline int32_t u_at(fast_grid_t *g, int32_t gq)
{
    uint32_t k = g->k; /* at most nk - 2: gk[k + 1] is a knot */
    while (gq >= g->gk[k + 1u] && k + 2u < g->nk)
        k++;
    g->k = k;
    int64_t d = (int64_t)gq - g->gk[k];
    if (d > 2 * (int64_t)Q16 + ((int64_t)g->gk[k + 1u] - g->gk[k]))
        d = 2 * (int64_t)Q16 + ((int64_t)g->gk[k + 1u] - g->gk[k]);
    if (d < -2 * (int64_t)Q16)
        d = -2 * (int64_t)Q16;
    /* knot_u(c, k): k <= nk - 2 = ceil(n / FAST_KNOT_PX) - 1, so k
     * FAST_KNOT_PX < n */
    return (int32_t)(k * (uint32_t)FAST_KNOT_PX * (uint32_t)Q16) + (int32_t)((d * g->ik[k]) >> 24);
}

/* The cells of excl (a word per 32 cells) erased and not counted as the
 * view's bits (c->nexcl of them): a blank, or outside a part of the view. */
static void apply_excl(det_ctx_t *c, const uint32_t *excl)
{
    const uint32_t words = (c->ncells + 31u) / 32u;
    uint32_t nx = 0;
    for (uint32_t k = 0; k < words; k++) {
        if (excl[k] == 0u)
            continue;
        nx += plim_popcount32(excl[k]);
        c->nerased += plim_popcount32(excl[k] & ~c->erased[k]);
        c->erased[k] |= excl[k];
    }
    c->nexcl = nx;
}

/* The cells outside a part of the view [part_lo, part_hi) into excl. */
static void exclude_outside(const det_ctx_t *c, uint32_t *excl)
{
    for (uint32_t k = 0; k < c->ncells; k++)
        if (k < c->part_lo || k >= c->part_hi)
            excl[k >> 5] |= 1u << (k & 31u);
}

/* The decode of the view's bits against window w (step 3), the winner's
 * predicted bits into pred (where step 4 wants them), the erasures into
 * res; not PLIM_DET_OK: res->status says why. */
static int decode(det_ctx_t *c, const det_window_t *w, det_decode_t *d, uint32_t *pred,
                  plim_det_result_t *res)
{
    c->pred_out = pred;
    const int st = det_decode_window(c, w, d);
    c->pred_out = NULL;
    res->erased = c->nerased;
    if (st != PLIM_DET_OK)
        res->status = st;
    return st;
}

/* The bits of the cells gfirst .. gfirst + ncells - 1 on grid g (step 2),
 * in two passes over the cells: their levels and each block's lowest and
 * highest level; then each block's threshold and the bits and erasures a
 * cell at a time into words (slice.c's way). With find, the blanks added
 * to excl (a word per 32 cells, zero); without, excl as it is (the cells read again
 * on a grid that moved: the same cells left out). Then the cells of excl
 * erased, not counted as the view's bits. */
static void read_bits(det_ctx_t *c, fast_grid_t *g, uint32_t *excl, int find)
{
    const uint32_t L = c->ncells, nb = (L + FAST_BLOCK_CELLS - 1u) / FAST_BLOCK_CELLS;
    /* each block's lowest and highest level, in the transitions' workspace
     * (free until step 4; PLIM_DET_MAX_EDGES(n) >= nb entries): the low and
     * the high 16 bits of epos[q] */
    uint32_t *const bm = (uint32_t *)(void *)c->epos;
    uint16_t *const level = c->level;
    int32_t gq = c->gfirst * Q16 + Q16 / 4; /* g + 1/4 of cell j, bits Q16 */
    /* the block's lowest and highest level so far, its cells still to come */
    uint32_t vmin = 65535u, vmax = 0u, left = FAST_BLOCK_CELLS;
    walk_set(g, 0);
    for (uint32_t j = 0; j < L; j++, gq += Q16) {
        /* the central half: u at g + 1/4, and half a bit on at the local slope */
        const int32_t ua = u_at(g, gq);
        const int32_t half = (int32_t)(((int64_t)Q16_HALF * g->ik[g->k]) >> 24);
        const uint32_t v = (uint16_t)det_mean_over(c, ua, ua + half);
        level[j] = (uint16_t)v;
        vmin = v < vmin ? v : vmin;
        vmax = v > vmax ? v : vmax;
        if (--left == 0u) { /* a block's end */
            bm[j / FAST_BLOCK_CELLS] = vmin | (vmax << 16);
            vmin = 65535u;
            vmax = 0u;
            left = FAST_BLOCK_CELLS;
        }
    }
    if (L % FAST_BLOCK_CELLS != 0u) /* the last block, short */
        bm[L / FAST_BLOCK_CELLS] = vmin | (vmax << 16);
    /* the bit: level below t, the sign of v - t; erased: slice.c's
     * confidence rule, within det_erase_reach() of t. Both go in at bit
     * 31: after 32 cells, cell j sits at bit j mod 32 */
    uint32_t wb = 0, we = 0, nerased = 0;
    int32_t cv = 0; /* the view's contrast: the largest of three blocks' */
    for (uint32_t q = 0, j = 0; q < nb; q++) {
        /* three blocks: this one and its neighbours, shifted to stay inside */
        uint32_t lo = q > 0u ? q - 1u : 0u, hi = lo + 2u;
        if (hi >= nb) {
            hi = nb - 1u;
            lo = hi >= 2u ? hi - 2u : 0u;
        }
        int32_t mn = 65535, mx = 0;
        for (uint32_t x = lo; x <= hi; x++) {
            const int32_t bl = (int32_t)(bm[x] & 0xFFFFu), bh = (int32_t)(bm[x] >> 16);
            mn = bl < mn ? bl : mn;
            mx = bh > mx ? bh : mx;
        }
        cv = mx - mn > cv ? mx - mn : cv;
        const int32_t t = (mn + mx) / 2, reach = det_erase_reach(mx - mn);
        const uint32_t span = 2u * (uint32_t)reach;
        const uint32_t end = j + FAST_BLOCK_CELLS < L ? j + FAST_BLOCK_CELLS : L;
        for (; j < end; j++) {
            const int32_t x = (int32_t)level[j] - t;
            const uint32_t e = (uint32_t)(x + reach) <= span;
            wb = (wb >> 1) | ((uint32_t)x & 0x80000000u);
            we = (we >> 1) | (e << 31);
            nerased += e;
        }
        if ((j & 31u) == 0u) { /* 32 cells more: four whole blocks */
            c->bits[(j >> 5) - 1u] = wb;
            c->erased[(j >> 5) - 1u] = we;
        }
    }
    if ((L & 31u) != 0u) { /* the last L mod 32 cells, from bit 32 - L mod 32 down */
        c->bits[L >> 5] = wb >> (32u - (L & 31u));
        c->erased[L >> 5] = we >> (32u - (L & 31u));
    }
    c->nerased = nerased;
    /* a blank: more cells in a row than the sequence's longest run
     * (degree cells), their levels within a quarter of the view's contrast
     * of each other: not code (a joint's surface, a wide smudge). Such a
     * run holds a whole block of that spread: without one, none */
    const uint32_t run_min = c->cfg->seq->degree + 1u;
    const int32_t band = cv / 4;
    /* (a run of 2 FAST_BLOCK_CELLS - 1 cells or more holds a whole block;
     * a shorter one, of a sequence of degree 13 or less, is looked for
     * without the blocks) */
    uint32_t flat_block = find && run_min < 2u * FAST_BLOCK_CELLS - 1u;
    for (uint32_t q = 0; find && q < L / FAST_BLOCK_CELLS; q++) /* the whole blocks */
        flat_block |= (int32_t)(bm[q] >> 16) - (int32_t)(bm[q] & 0xFFFFu) <= band;
    uint32_t start = 0;
    int32_t rmin = level[0], rmax = level[0];
    for (uint32_t j = 1; flat_block && j <= L; j++) {
        const int32_t v = j < L ? (int32_t)level[j] : -65536;
        const int32_t lo = v < rmin ? v : rmin, hi = v > rmax ? v : rmax;
        if (j < L && hi - lo <= band) {
            rmin = lo;
            rmax = hi;
            continue;
        }
        if (j - start >= run_min)
            for (uint32_t k = start; k < j; k++)
                excl[k >> 5] |= 1u << (k & 31u);
        start = j;
        if (j < L)
            rmin = rmax = v;
    }
    apply_excl(c, excl);
}

/* After the transitions are located (step 4), each one's r (Q16 >> 2: Q14,
 * below 1e-4 bit of b r) in egi and its y = egi - F(r) (bits Q16) in epos:
 * F is evaluated once per transition. Returns 0 with the transition dropped
 * when |y| is 3 bits or more (not a transition of this grid). */
static void to_line_form(det_ctx_t *c, const det_fit_t *f)
{
    for (uint32_t j = 0; j < c->ne; j++) {
        const int32_t r = det_r_of_u(c, c->epos[j]);
        const int64_t y = (int64_t)c->egi[j] * Q16 - det_fit_eval(f, r, NULL);
        if (y >= 3 * (int64_t)Q16 || y <= -3 * (int64_t)Q16) {
            c->eflag[j] |= DET_EDGE_DROP;
            c->epos[j] = 0;
        } else {
            c->epos[j] = (int32_t)y;
        }
        c->egi[j] = (int16_t)(r >> 2);
    }
}

/* The residual G - egi of transition j (line form) for a + b r, the ink
 * spread e taken out (rising -e, falling +e), bits Q16. */
DET_NOINLINE static int64_t line_resid(const det_ctx_t *c, uint32_t j, int64_t a, int64_t b, int64_t e)
{
    const int64_t r = (int64_t)c->egi[j] * 4;
    return a + ((b * r) >> 16) - c->epos[j] + (c->eamp[j] > 0 ? -e : e);
}

/* a + b r least squares through the transitions (line form) not dropped,
 * y corrected by the ink spread e (rising +e, falling -e): 0 when fewer
 * than FAST_MIN_EDGES or no spread in r. With fix_b, a alone, *b kept (a
 * part of the view: its transitions lie to one side, where b would tilt
 * the line about them; the scale is the mount's). Sums: |r| <= 2^16,
 * |y| < 2^18, at most PLIM_DET_MAX_EDGES(4096) = 1040 < 2^11 terms:
 * sum r y < 2^45. */
int det_fast_line(const det_ctx_t *c, int64_t e, int64_t *a, int64_t *b, uint32_t *used,
                  int64_t *lev_q24, int fix_b)
{
    int64_t n = 0, sr = 0, sy = 0, srr = 0, sry = 0;
    for (uint32_t j = 0; j < c->ne; j++) {
        if (c->eflag[j] & DET_EDGE_DROP)
            continue;
        const int64_t r = (int64_t)c->egi[j] * 4;
        const int64_t y = (int64_t)c->epos[j] + (c->eamp[j] > 0 ? e : -e);
        n++;
        sr += r;
        sy += y;
        srr += r * r;
        sry += r * y;
    }
    *used = (uint32_t)n;
    if (n < (int64_t)FAST_MIN_EDGES)
        return 0;
    const int64_t crr = srr - (sr * sr) / n, cry = sry - (sr * sy) / n;
    if (crr <= (n * Q16) >> 4) /* r spread over less than 1/256 of the half-width */
        return 0;
    if (!fix_b)
        *b = (cry * Q16) / crr;
    *a = (sy - ((*b * sr) >> 16)) / n;
    /* the leverage of r = 0 for the line: 1 / n + mean(r)^2 / crr (Q24;
     * mean(r)^2 < 2^32 Q32, shifted by 24 below 2^56); with b kept, that
     * of the line all the same: b is the last grid's, whose error the
     * reading carries to r = 0 as far as the transitions lie from it */
    const int64_t rbar = sr / n;
    *lev_q24 = ((int64_t)1 << 24) / n + ((rbar * rbar) << 24) / crr;
    return 1;
}

void det_grid_keep(det_ctx_t *c, const det_decode_t *d)
{
    det_grid_state_t *g = c->grid_out;
    const int64_t period = c->cfg->seq->period;
    int64_t a = c->add_a_q16;
    /* whole bits of a into base: |a| <= 1/2 bit, so that G keeps its range */
    const int64_t s = (a + Q16_HALF) >> 16;
    a -= s * Q16;
    /* forward T = K + G - gfirst, reverse T = K + 1 - (G - gfirst) */
    int64_t base = d->reverse ? (int64_t)d->k + 1 + c->gfirst - s : (int64_t)d->k - c->gfirst + s;
    base %= period;
    if (base < 0)
        base += period;
    g->valid = 1;
    g->n = c->n;
    g->reverse = d->reverse;
    g->base = base;
    g->a_q16 = a;
    g->b_q16 = c->add_b_q16;
    g->base_var_q32 = c->base_var_q32 != UINT64_MAX ? c->base_var_q32 : det_fit_var0_q32(&c->fit);
    g->seq_known = c->seq_known;
    g->seq_k = c->seq_k;
    g->seq_state = c->seq_state;
    g->fit = c->keep_fit != NULL ? *c->keep_fit : c->fit;
}

int plim_det_run_fast(const plim_det_config_t *cfg, const plim_det_prior_t *prior,
                      const plim_det_grid_t *last, int64_t pred_q16, const uint16_t *profile,
                      uint32_t n, void *work, size_t work_bytes, plim_det_result_t *res,
                      plim_det_grid_t *next)
{
    if (res == NULL)
        return PLIM_E_NULL;
    det_clear(res, PLIM_DET_BAD_INPUT);
    if (cfg == NULL || prior == NULL || last == NULL || profile == NULL || work == NULL)
        return PLIM_E_NULL;
    if (!det_config_ok(cfg) || !det_prior_ok(prior, cfg->seq->period))
        return PLIM_E_CONFIG;
    if (n < PLIM_DET_MIN_SAMPLES || n > PLIM_DET_MAX_SAMPLES)
        return PLIM_E_LENGTH;
    if (work_bytes < plim_det_work_bytes(n) || ((uintptr_t)work & 3u) != 0u)
        return PLIM_E_WORKSPACE;
    res->tracked = 1;
    res->status = PLIM_DET_NOT_FOUND;
    const det_grid_state_t *st = (const det_grid_state_t *)(const void *)last;
    const int64_t period = (int64_t)cfg->seq->period * Q16;
    if (st->valid != 1u || st->n != n || st->reverse != prior->reverse || pred_q16 < 0 ||
        pred_q16 >= period)
        return PLIM_OK; /* no grid for this view: not valid, the caller falls back */
    const det_fit_t base_fit = st->fit; /* next may be last */
    det_ctx_t c;
    det_ctx_init(&c, cfg, prior, NULL);
    c.fit_terms = base_fit.terms;
    c.seq_known = st->seq_known;
    c.seq_k = st->seq_k;
    c.seq_state = st->seq_state;
    /* the shape F carries its reading's error into every fast reading from
     * it: FAST_SIGMA_BASE_Q8 / 256 of that reading's variance of G(0) is
     * added to this one's (docs/tracking.md, "The fast path") */
    c.base_var_q32 = st->base_var_q32 < ((uint64_t)1 << 40) ? st->base_var_q32 : ((uint64_t)1 << 40);
    c.var_extra_q32 = (c.base_var_q32 * FAST_SIGMA_BASE_Q8) >> 8;
    det_ctx_view(&c, profile, n, work);

    /* 1. the grid moved to the prediction: T(0) = base + s (F(0) + a) */
    fast_grid_t g;
    g.f = &base_fit;
    g.b = st->b_q16;
    const int64_t f0 = det_fit_eval(&base_fit, 0, NULL);
    int64_t dlt = (pred_q16 - (st->base * Q16 + (st->reverse ? -(f0 + st->a_q16) : f0 + st->a_q16))) %
                  period;
    if (dlt < 0)
        dlt += period;
    if (dlt >= period / 2)
        dlt -= period; /* the shorter way round the tape */
    int64_t a = st->a_q16 + (st->reverse ? -dlt : dlt);
    a -= ((a + Q16_HALF) >> 16) * Q16; /* whole bits only relabel the cells */
    g.a = a;
    if (!grid_setup(&c, &g)) {
        res->status = PLIM_DET_BAD_FIT;
        return PLIM_OK;
    }
    /* cells at least 60 % in view, as det_grid() */
    const int64_t g_lo = g.gk[0], g_hi = g.gk[g.nk - 1u];
    const int64_t gfirst = (g_lo - (4 * Q16) / 10 + Q16 - 1) >> 16, glast = (g_hi + (4 * Q16) / 10) >> 16;
    if (glast - gfirst < 1 || (uint64_t)(glast - gfirst) > c.max_cells) {
        res->status = PLIM_DET_NO_TAPE;
        return PLIM_OK;
    }
    c.gfirst = (int32_t)gfirst;
    c.ncells = (uint32_t)(glast - gfirst);
    res->bits = c.ncells;
    if (c.ncells > FAST_MAX_CELLS)
        return PLIM_OK; /* not_found: the tracked pipeline's */
    if (c.ncells < cfg->min_bits) {
        res->status = PLIM_DET_FEW_BITS;
        return PLIM_OK;
    }
    int64_t dg0;
    const int64_t g0 = grid_g(&c, &g, (int32_t)(n * (uint32_t)Q16_HALF), &dg0);
    if (dg0 <= 0) {
        res->status = PLIM_DET_BAD_FIT;
        return PLIM_OK;
    }
    c.ppb0_q16 = (int32_t)(((int64_t)(n / 2u) * Q16 * Q16) / dg0);

    /* 2. the bits; 3. the decode against the window */
    /* read_bits()'s blanks and a part's outside (views of FAST_MAX_CELLS cells at most) */
    uint32_t excl[(FAST_MAX_CELLS + 31u) / 32u] = {0};
    read_bits(&c, &g, excl, 1);
    if (c.ncells - c.nexcl < cfg->min_bits) {
        res->status = PLIM_DET_FEW_BITS;
        return PLIM_OK;
    }
    det_window_t w;
    det_window_at(&c, prior, g0, &w);
    det_decode_t d;
    det_locate_t loc;
    /* a window of more than PLIM_DET_WINDOW_SCAN offsets (a long stall, a
     * slow frame rate) is the tracked pipeline's: its lookup decode is not
     * repeated here (nor its stack) */
    if (w.count > PLIM_DET_WINDOW_SCAN) {
        res->status = PLIM_DET_NOT_FOUND;
        return PLIM_OK;
    }
    if (decode(&c, &w, &d, loc.pred, res) != PLIM_DET_OK)
        return PLIM_OK;
    /* a view no offset reads whole (a joint's blank, a stretch printed for
     * another position, at one end): a part of it, decoded again alone
     * (one without disagreements has nothing to leave out). Unlike the
     * full pipeline's part (detect.c), it need not hold the reference
     * point 16 cells inside: the grid is not fitted over the part but
     * kept from the last full reading of a whole view (F, its shape), and
     * only the line a + b r comes from the part's transitions, so that the
     * reading beyond the part is F's, not an extrapolation of a model
     * fitted there. Its bound counts the 2 L parts it was chosen from */
    if (w.count <= DET_PART_WINDOW && d.errors != 0u && det_whole_fails(&c, cfg, &d, w.count, 1) &&
        det_choose_part(&c, cfg, &d, 0)) {
        /* the reference point's cell inside the part, or on a blank: a
         * reading may reach across a blank (nothing there to read), not
         * across code that says another thing (that code is there to be
         * read: the stretch's own reading, a cold decode's) */
        const int64_t rc = (g0 >> 16) - (int64_t)c.gfirst;
        if ((rc < (int64_t)c.part_lo || rc >= (int64_t)c.part_hi) &&
            (rc < 0 || rc >= (int64_t)c.ncells || !det_bit(excl, (uint32_t)rc))) {
            res->status = PLIM_DET_NOT_FOUND;
            return PLIM_OK;
        }
        exclude_outside(&c, excl);
        apply_excl(&c, excl);
        if (decode(&c, &w, &d, loc.pred, res) != PLIM_DET_OK)
            return PLIM_OK;
    }
    res->reverse = (uint8_t)d.reverse;

    /* 4. the transitions the offset predicts */
    det_locate_init_pred(&c, NULL, c.ppb0_q16 / 2, &loc);
    walk_set(&g, 0);
    uint32_t want[DET_VIEW_WORDS]; /* det_wanted_mask() writes the view's words */
    const uint32_t words = (c.ncells + 31u) / 32u;
    det_wanted_mask(&c, loc.pred, want);
    uint32_t wanted = 0;
    for (uint32_t wd = 0; wd < words; wd++)
        wanted += plim_popcount32(want[wd]);
    /* at most about FAST_MAX_EDGES of them, evenly over the view: two
     * neighbours of every 2 step */
    const uint32_t step = (wanted + FAST_MAX_EDGES - 1u) / FAST_MAX_EDGES;
    uint32_t ne = 0, expected = 0, i = 0, phase = 0; /* phase: (i / 2) mod step */
    for (uint32_t wd = 0; wd < words; wd++) {
        for (uint32_t x = want[wd]; x != 0u && ne < c.max_edges; x &= x - 1u, i++) {
            const uint32_t keep = phase == 0u;
            if ((i & 1u) != 0u)
                phase = phase + 1u == step ? 0u : phase + 1u;
            if (!keep)
                continue; /* in pairs: a rising and a falling one (the ink spread) */
            const uint32_t j = wd * 32u + plim_lsb32(x);
            expected++;
            const int32_t u = u_at(&g, (c.gfirst + (int32_t)j) * Q16);
            int32_t pos;
            if (!det_locate_edge_how(&c, &loc, j, u, 1, &pos))
                continue;
            c.epos[ne] = pos;
            c.egi[ne] = (int16_t)(c.gfirst + (int32_t)j);
            c.eflag[ne] = 0;
            c.eamp[ne] = (int8_t)(det_bit(loc.pred, j - 1u) == 1u ? 1 : -1);
            ne++;
        }
    }
    c.ne = ne;
    c.expected = expected;
    res->edges = ne;
    /* 5. the line; the ink spread from the residuals of each kind (as
     * refine.c); outliers over 0.25 bit after it; the line again */
    to_line_form(&c, &base_fit);
    int64_t fa, fb = g.b;
    uint32_t used;
    int64_t lev;
    const int fix_b = c.nexcl != 0u;
    if (!det_fast_line(&c, 0, &fa, &fb, &used, &lev, fix_b)) {
        res->status = PLIM_DET_BAD_FIT;
        return PLIM_OK;
    }
    int64_t sr = 0, sf = 0, nr = 0, nf = 0;
    for (uint32_t j = 0; j < ne; j++) {
        if (c.eflag[j] & DET_EDGE_DROP)
            continue;
        const int64_t e = line_resid(&c, j, fa, fb, 0);
        if (c.eamp[j] > 0) {
            sr += e;
            nr++;
        } else {
            sf += e;
            nf++;
        }
    }
    const int64_t ink = (nr > 0 && nf > 0) ? (sr / nr - sf / nf) / 2 : 0;
    uint32_t dropped = 0;
    for (uint32_t j = 0; j < ne; j++) {
        if (c.eflag[j] & DET_EDGE_DROP)
            continue;
        const int64_t e = line_resid(&c, j, fa, fb, ink);
        if (e > Q16 / 4 || e < -Q16 / 4) {
            c.eflag[j] |= DET_EDGE_DROP;
            dropped++;
            if (c.eamp[j] > 0)
                nr--;
            else
                nf--;
        }
    }
    if (nr < FAST_MIN_KIND || nf < FAST_MIN_KIND) {
        /* the ink spread from one or two transitions of a kind, one of
         * them a quarter bit off, moves the whole line by it (a count that
         * the outliers only lower: before them it is at least as large) */
        res->status = PLIM_DET_BAD_FIT;
        return PLIM_OK;
    }
    if ((ink != 0 || dropped != 0u) && !det_fast_line(&c, ink, &fa, &fb, &used, &lev, fix_b)) {
        res->status = PLIM_DET_BAD_FIT;
        return PLIM_OK;
    }
    uint64_t ss = 0;
    for (uint32_t j = 0; j < ne; j++) {
        if (c.eflag[j] & DET_EDGE_DROP)
            continue;
        const int64_t e = line_resid(&c, j, fa, fb, ink);
        ss += (uint64_t)(e * e);
    }
    /* c->fit: the line's statistics for det_finish() (its transitions, their
     * residual, two terms and its leverage: sigma from this frame's line,
     * plus the variance F carries); the grid kept is F plus the line */
    c.fit = base_fit;
    c.fit.used = used;
    c.fit.rms_q16 = (int64_t)det_isqrt64(ss / used);
    c.fit.terms = 2u;
    c.fit.lev0 = lev;
    c.keep_fit = &base_fit;

    /* 6. a grid that moved reads its bits again: the count of the offset's
     * disagreements is the larger of the two (det_back()) */
    const int64_t da = fa - g.a, db = fb - g.b;
    g.a = fa;
    g.b = fb;
    const int64_t moved = (da < 0 ? -da : da) + (db < 0 ? -db : db);
    if (moved > (int64_t)FAST_MAX_MOVE_Q16) {
        /* the prediction was too far off for the cells read on it */
        res->status = PLIM_DET_BAD_FIT;
        return PLIM_OK;
    }
    if (moved > Q16 / 20) {
        if (!grid_setup(&c, &g)) {
            res->status = PLIM_DET_BAD_FIT;
            return PLIM_OK;
        }
        read_bits(&c, &g, excl, 0);
        uint32_t e = 0;
        for (uint32_t j = 0; j < c.ncells; j++)
            e += (det_bit(loc.pred, j) ^ det_bit(c.bits, j)) & (det_bit(c.erased, j) ^ 1u);
        if (e > d.errors)
            d.errors = e;
    }

    /* 7. the reading and its rules */
    int64_t dg;
    const int64_t gref = grid_g(&c, &g, (int32_t)(n * (uint32_t)Q16_HALF), &dg);
    if (dg <= 0) {
        res->status = PLIM_DET_BAD_FIT;
        return PLIM_OK;
    }
    const uint32_t ppb = (uint32_t)(((int64_t)(n / 2u) * Q16 * Q16) / dg);
    c.add_a_q16 = fa;
    c.add_b_q16 = fb;
    c.grid_out = next != NULL ? (det_grid_state_t *)(void *)next : NULL;
    det_finish(&c, cfg, &d, gref, ppb, w.count, 1, res);
    res->tracked = 1;
    /* a part's line models that part alone: the next frame starts from
     * last's grid again */
    if (res->valid && c.part_hi != 0u && next != NULL && next != last)
        *next = *last;
    return PLIM_OK;
}
