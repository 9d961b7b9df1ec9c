/*
 * refine.c - the position of the reference point to a fraction of a bit.
 *
 * Once the offset is known, the decoded sequence says exactly where every
 * transition in view must be: at each boundary g whose two cells differ.
 * Each one is re-located where the profile crosses the local mid-level
 * (level[g-1] + level[g]) / 2 (linear interpolation between the two samples
 * that straddle it, Q16), searching half a bit either side of the grid's
 * prediction; transitions the profile does not show (dirt) are skipped.
 * Rising and falling transitions alternate, so ink spread and asymmetric
 * blur, which move them in opposite directions, cancel in the fit.
 * The grid model is then refitted to these transitions alone (outliers over
 * 0.25 bit dropped once) and evaluated at the reference point: G_ref (Q16
 * bits) and the pixels per bit there (Q16).
 */
#include "det_internal.h"

/* Crossing of level t between samples i and i+1, Q16 sensor coordinate. */
static int32_t crossing(const det_ctx_t *c, uint32_t i, int32_t t)
{
    int32_t a = c->p[i], b = c->p[i + 1u];
    int32_t frac = (int32_t)(((int64_t)(t - a) * Q16) / (b - a));
    return (int32_t)(i * (uint32_t)Q16) + Q16_HALF + frac;
}

int det_refine(det_ctx_t *c, const det_decode_t *d, int64_t *g_ref_q16,
               uint32_t *ppb_q16)
{
    uint32_t pred[(PLIM_DET_MAX_CELLS(PLIM_DET_MAX_SAMPLES) + 31u) / 32u];
    const uint32_t L = c->ncells;
    det_predict(c->cfg->seq, d, L, pred);
    const int32_t half_bit = (int32_t)(c->ppb0_q16 / 2);
    uint32_t ne = 0;
    for (uint32_t j = 1; j < L && ne < c->max_edges; j++) {
        uint32_t b0 = det_bit(pred, j - 1u), b1 = det_bit(pred, j);
        if (b0 == b1)
            continue;
        const int rising = b0 == 1u; /* black to white: dark to bright */
        const int32_t t = ((int32_t)c->level[j - 1u] + (int32_t)c->level[j]) / 2;
        const int32_t u = det_u_of_g(c, (c->gfirst + (int32_t)j) * Q16);
        int32_t lo = (u - half_bit) >> 16, hi = (u + half_bit) >> 16;
        if (lo < 0)
            lo = 0;
        if (hi > (int32_t)c->n - 2)
            hi = (int32_t)c->n - 2;
        int32_t best = 0, bestd = INT32_MAX;
        for (int32_t i = lo; i <= hi; i++) {
            int32_t a = c->p[i], b = c->p[i + 1];
            int hit = rising ? (a < t && b >= t) : (a > t && b <= t);
            if (!hit)
                continue;
            int32_t x = crossing(c, (uint32_t)i, t);
            int32_t dist = x > u ? x - u : u - x;
            if (dist < bestd) {
                bestd = dist;
                best = x;
            }
        }
        if (bestd == INT32_MAX)
            continue;
        c->epos[ne] = best;
        c->egi[ne] = (int16_t)(c->gfirst + (int32_t)j);
        c->eflag[ne] = 0;
        c->eamp[ne] = (int16_t)(rising ? 1 : -1);
        ne++;
    }
    c->ne = ne;
    const int32_t u0 = (int32_t)(c->n * (uint32_t)Q16_HALF), half = (int32_t)(c->n / 2u);
    const uint32_t terms = c->fit_terms;
    int err = det_fit_edges(&c->fit, terms, half, u0, c->epos, c->egi, c->eflag, ne);
    if (err != PLIM_OK)
        return PLIM_DET_NO_TAPE;
    uint32_t dropped = 0;
    for (uint32_t j = 0; j < ne; j++) {
        int64_t g = det_fit_eval(&c->fit, det_r_of_u(c, c->epos[j]), NULL);
        int64_t e = g - (int64_t)c->egi[j] * Q16;
        if (e > Q16 / 4 || e < -Q16 / 4) {
            c->eflag[j] |= DET_EDGE_DROP;
            dropped++;
        }
    }
    if (dropped != 0u) {
        err = det_fit_edges(&c->fit, terms, half, u0, c->epos, c->egi, c->eflag, ne);
        if (err != PLIM_OK)
            return PLIM_DET_NO_TAPE;
    }
    int64_t dg;
    *g_ref_q16 = det_fit_eval(&c->fit, 0, &dg);
    if (dg <= 0)
        return PLIM_DET_BAD_FIT;
    /* dG/dr bits per unit r; r = 1 is N/2 pixels */
    *ppb_q16 = (uint32_t)(((int64_t)half * Q16 * Q16) / dg);
    return PLIM_DET_OK;
}
