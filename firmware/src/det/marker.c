/*
 * marker.c - marker mode: which loaded PLIM markers a profile shows.
 *
 * The bits come from the same stages as position mode (conditioning, edges,
 * grid, slicing). For each loaded pattern of degree M, the parity check of
 * every (M+1)-bit window, XOR_j a_j b[t+j] (report section 3.1: the window
 * ANDed with the polynomial has even parity), is 0 along a true marker.
 * Maximal runs of passing checks cover R + M bits; runs of at least
 * len_check bits are detections (report section 3.4). Runs are split where
 * M zeros in a row appear (a blank margin satisfies every polynomial).
 * Reversed reading: bits read against the marker satisfy the reciprocal
 * polynomial, checked with the polynomial word itself as the mask.
 */
#include "det_internal.h"
#include "plim_bits.h"

static int loaded(const plim_marker_config_t *cfg, uint32_t degree, uint32_t poly)
{
    for (uint32_t i = 0; i < cfg->count; i++)
        if (cfg->patterns[i].degree == degree && cfg->patterns[i].poly == poly)
            return 1;
    return 0;
}

static void report(const det_ctx_t *c, const plim_marker_pattern_t *pat, uint32_t reverse,
                   uint32_t t0, uint32_t len, plim_marker_t *out, uint32_t max_out,
                   uint32_t *found)
{
    if (*found >= max_out)
        return;
    plim_marker_t *mk = &out[*found];
    det_cursor_t cur;
    det_cursor_init(c, &cur);
    int32_t a = det_cursor_u(c, &cur, (c->gfirst + (int32_t)t0) * Q16);
    int32_t mid = det_cursor_u(c, &cur, (c->gfirst * 2 + (int32_t)(2u * t0 + len)) * Q16_HALF);
    int32_t b = det_cursor_u(c, &cur, (c->gfirst + (int32_t)(t0 + len)) * Q16);
    int32_t first = a >> 16, last = (b - 1) >> 16;
    if (first < 0)
        first = 0;
    if (last >= (int32_t)c->n)
        last = (int32_t)c->n - 1;
    int64_t dg;
    (void)det_fit_eval(&c->fit, det_r_of_u(c, mid), &dg);
    mk->id = pat->id;
    mk->degree = pat->degree;
    mk->reverse = (uint8_t)reverse;
    mk->first = (uint32_t)first;
    mk->last = (uint32_t)last;
    mk->bits = len;
    mk->ppb_q16 = dg > 0 ? (uint32_t)(((int64_t)(c->n / 2u) * Q16 * Q16) / dg) : 0u;
    (*found)++;
}

/* Runs of passing parity checks for one mask over the bits in view. */
static void scan(const det_ctx_t *c, const plim_marker_pattern_t *pat, uint32_t mask,
                 uint32_t reverse, uint32_t len_check, plim_marker_t *out,
                 uint32_t max_out, uint32_t *found)
{
    const uint32_t m = pat->degree, L = c->ncells;
    if (L < m + 1u)
        return;
    uint32_t w = 0; /* bits t..t+M, bit j = b[t+j] */
    for (uint32_t j = 0; j < m; j++)
        w |= det_bit(c->bits, j) << j;
    uint32_t run_start = 0, run = 0;
    for (uint32_t t = 0; t + m < L; t++) {
        w |= det_bit(c->bits, t + m) << m;
        int pass = plim_parity32(w & mask) == 0u && (w & ((1u << m) - 1u)) != 0u &&
                   (w >> 1) != 0u;
        if (pass) {
            if (run == 0u)
                run_start = t;
            run++;
        }
        if (!pass || t + m + 1u == L) {
            if (run != 0u && run + m >= len_check)
                report(c, pat, reverse, run_start, run + m, out, max_out, found);
            run = 0;
        }
        w >>= 1;
    }
}

int plim_det_markers(const plim_marker_config_t *cfg, const uint16_t *profile,
                     uint32_t n, void *work, size_t work_bytes,
                     plim_marker_t *out, uint32_t max_out, uint32_t *found)
{
    if (found == NULL)
        return PLIM_E_NULL;
    *found = 0;
    if (cfg == NULL || out == NULL || cfg->patterns == NULL)
        return PLIM_E_NULL;
    if (cfg->count == 0u || cfg->count > 256u)
        return PLIM_E_CONFIG;
    for (uint32_t i = 0; i < cfg->count; i++) {
        const plim_marker_pattern_t *p = &cfg->patterns[i];
        if (p->degree < PLIM_SEQ_MIN_DEGREE || p->degree > PLIM_SEQ_MAX_DEGREE ||
            (p->poly >> p->degree) != 1u)
            return PLIM_E_CONFIG;
        if (cfg->len_check != 0u && cfg->len_check < p->degree + 1u)
            return PLIM_E_CONFIG;
    }
    det_ctx_t c;
    det_ctx_init(&c, NULL, NULL, NULL);
    c.fit_terms = 4;
    int st;
    int err = det_front(&c, profile, n, work, work_bytes, &st);
    if (err != PLIM_OK)
        return err;
    if (st != PLIM_DET_OK)
        return PLIM_OK;
    for (uint32_t i = 0; i < cfg->count; i++) {
        const plim_marker_pattern_t *p = &cfg->patterns[i];
        const uint32_t m = p->degree;
        const uint32_t len = cfg->len_check ? cfg->len_check : m + 20u;
        const uint32_t recip = plim_reverse_bits(p->poly, m + 1u);
        /* forward: mask bit j = a_j = coefficient of x^(M-j) = recip bit j */
        scan(&c, p, recip, 0, len, out, max_out, found);
        if (recip != p->poly && !loaded(cfg, m, recip))
            scan(&c, p, p->poly, 1, len, out, max_out, found);
    }
    return PLIM_OK;
}
