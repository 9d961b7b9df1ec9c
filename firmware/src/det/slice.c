/*
 * slice.c - one bit per cell of the grid, with a confidence.
 *
 * Level of cell g: the exact mean of the profile over the central half of
 * the cell, u in [u(g+1/4), u(g+3/4)] (profile units; each sample weighted
 * by its overlap, Q16 arithmetic in int64).
 * Threshold: every kept transition between cells g-1 and g gives a local
 * mid-level (level[g-1] + level[g]) / 2 and contrast |level[g] -
 * level[g-1]|; a cell's threshold and contrast are interpolated (in g)
 * between the nearest kept transitions on either side, so illumination
 * gradients, vignetting and the long runs of the sequence do not matter.
 * Bit: 1 (black) when the level is below the threshold. Confidence:
 * 255 * |level - threshold| / (contrast / 2); below DET_ERASE_CONF the bit
 * is an erasure (decode.c leaves it out of counts). Only that decision is
 * kept (one bit per cell), to keep the workspace small.
 */
#include "det_internal.h"

/* The integral of the profile over [a, b): det_integral_in(), for the
 * stages that do not inline it. */
int64_t det_integral(const det_ctx_t *c, int32_t a, int32_t b)
{
    return det_integral_in(c, a, b);
}

int det_slice(det_ctx_t *c)
{
    const uint32_t L = c->ncells;
    for (uint32_t w = 0; w < (L + 31u) / 32u; w++) {
        c->bits[w] = 0;
        c->erased[w] = 0;
    }
    c->nerased = 0;
    det_cursor_t cur;
    det_cursor_init(c, &cur);
    for (uint32_t j = 0; j < L; j++) {
        int32_t g = (c->gfirst + (int32_t)j) * Q16;
        int32_t ua = det_cursor_u(c, &cur, g + Q16 / 4);
        int32_t ub = det_cursor_u(c, &cur, g + (3 * Q16) / 4);
        c->level[j] = (uint16_t)det_mean_over(c, ua, ub);
    }
    /* sweep the kept transitions in order of boundary */
    int32_t lg = -1, lt = 0, lc = 0; /* left transition: cell index, threshold, contrast */
    uint32_t e = 0;
    uint32_t j = 0;
    while (j < L) {
        /* next kept transition strictly inside the view: boundary gi in (gfirst, gfirst+L) */
        int32_t rg = -1, rt = 0, rc = 0;
        while (e < c->ne) {
            if (!(c->eflag[e] & DET_EDGE_DROP)) {
                int32_t cell = c->egi[e] - c->gfirst; /* cell right of the boundary */
                if (cell >= 1 && cell < (int32_t)L && cell > lg) {
                    int32_t a = c->level[cell - 1], b = c->level[cell];
                    rg = cell;
                    rt = (a + b) / 2;
                    rc = b > a ? b - a : a - b;
                    break;
                }
            }
            e++;
        }
        uint32_t stop = rg >= 0 ? (uint32_t)rg : L;
        for (; j < stop; j++) {
            int32_t t, k;
            if (lg < 0 && rg < 0) {
                t = (int32_t)((c->vmin + c->vmax) / 2u);
                k = (int32_t)(c->vmax - c->vmin);
            } else if (lg < 0) {
                t = rt;
                k = rc;
            } else if (rg < 0) {
                t = lt;
                k = lc;
            } else {
                /* interpolate between boundaries lg and rg at cell centre
                 * j + 1/2: |level difference| < 2^16 times pos <= 2 L + 1
                 * < 2^13 stays in int32 */
                int32_t span = 2 * (rg - lg), pos = 2 * ((int32_t)j - lg) + 1;
                t = lt + ((rt - lt) * pos) / span;
                k = lc + ((rc - lc) * pos) / span;
            }
            int32_t v = c->level[j];
            if (v < t)
                c->bits[j >> 5] |= 1u << (j & 31u);
            int32_t d = v > t ? v - t : t - v;
            /* confidence 510 d / k below DET_ERASE_CONF, without the
             * division: floor(510 d / k) < C exactly when 510 d < C k */
            if (k <= 0 || (int64_t)d * 510 < (int64_t)DET_ERASE_CONF * k) {
                c->erased[j >> 5] |= 1u << (j & 31u);
                c->nerased++;
            }
        }
        if (rg < 0)
            break;
        lg = rg;
        lt = rt;
        lc = rc;
        e++;
    }
    /* a part of the view: the cells outside it read as erased */
    c->nexcl = 0;
    if (c->part_hi != 0u) {
        for (uint32_t k = 0; k < L; k++) {
            if ((k < c->part_lo || k >= c->part_hi) && !det_bit(c->erased, k)) {
                c->erased[k >> 5] |= 1u << (k & 31u);
                c->nerased++;
                c->nexcl++;
            }
        }
    }
    return PLIM_OK;
}
