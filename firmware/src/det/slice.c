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
    det_cursor_t cur;
    det_cursor_init(c, &cur);
    int32_t g = c->gfirst * Q16; /* cell j's left boundary, bits Q16 */
    for (uint32_t j = 0; j < L; j++, g += Q16) {
        const int32_t ua = det_cursor_u_in(c, &cur, g + Q16 / 4);
        const int32_t ub = det_cursor_u_in(c, &cur, g + (3 * Q16) / 4);
        c->level[j] = (uint16_t)det_mean_over(c, ua, ub);
    }
    /* sweep the kept transitions in order of boundary; the bits and
     * erasures of 32 cells are gathered in a word and stored at once */
    int32_t lg = -1, lt = 0, lc = 0; /* left transition: cell index, threshold, contrast */
    uint32_t e = 0, j = 0, nerased = 0, wb = 0, we = 0;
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
        const uint32_t stop = rg >= 0 ? (uint32_t)rg : L;
        /* threshold t = floor(tq / span) and contrast k = floor(kq / span)
         * at cell j, tq and kq stepping by ts and ks (all below 2^31) */
        int32_t tq, kq, ts = 0, ks = 0, span = 1;
        if (lg < 0 && rg < 0) {
            tq = (int32_t)((c->vmin + c->vmax) / 2u);
            kq = (int32_t)(c->vmax - c->vmin);
        } else if (lg < 0) {
            tq = rt;
            kq = rc;
        } else if (rg < 0) {
            tq = lt;
            kq = lc;
        } else {
            /* interpolate between boundaries lg and rg at cell centre
             * j + 1/2, pos = 2 (j - lg) + 1 < span = 2 (rg - lg):
             * t = lt + (rt - lt) pos / span with C's division, which is
             * floor((lt span + (rt - lt) pos + (span - 1 if rt < lt)) / span),
             * the numerator non-negative (t lies between lt and rt) and,
             * with |rt - lt| and lt below 2^16 and span <= 2 L < 2^13,
             * below 2^31; the same for k */
            const int32_t pos = 2 * ((int32_t)j - lg) + 1;
            span = 2 * (rg - lg);
            tq = lt * span + (rt - lt) * pos + (rt < lt ? span - 1 : 0);
            kq = lc * span + (rc - lc) * pos + (rc < lc ? span - 1 : 0);
            ts = 2 * (rt - lt);
            ks = 2 * (rc - lc);
        }
        for (; j < stop; j++, tq += ts, kq += ks) {
            const int32_t t = (int32_t)((uint32_t)tq / (uint32_t)span);
            const int32_t k = (int32_t)((uint32_t)kq / (uint32_t)span);
            const int32_t x = c->level[j] - t;
            const int32_t d = x < 0 ? -x : x;
            /* the bit: level below threshold, the sign of x. Erased:
             * confidence 510 d / k below DET_ERASE_CONF, without the
             * division: floor(510 d / k) < C exactly when 510 d < C k
             * (d and k below 2^16: in int32), or k <= 0; the sign of
             * (510 d - C k) | (k - 1). Both go in at bit 31, so after 32
             * cells cell j sits at bit j mod 32. */
            wb = (wb >> 1) | ((uint32_t)x & 0x80000000u);
            we = (we >> 1) |
                 ((uint32_t)((d * 510 - (int32_t)DET_ERASE_CONF * k) | (k - 1)) & 0x80000000u);
            if ((j & 31u) == 31u) {
                c->bits[j >> 5] = wb;
                c->erased[j >> 5] = we;
                nerased += plim_popcount32(we);
            }
        }
        if (rg < 0)
            break;
        lg = rg;
        lt = rt;
        lc = rc;
        e++;
    }
    if ((L & 31u) != 0u) { /* the last L mod 32 cells, from bit 32 - L mod 32 down */
        c->bits[L >> 5] = wb >> (32u - (L & 31u));
        c->erased[L >> 5] = we >> (32u - (L & 31u));
        nerased += plim_popcount32(c->erased[L >> 5]);
    }
    c->nerased = nerased;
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
