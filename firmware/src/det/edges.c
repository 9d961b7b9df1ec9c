/*
 * edges.c - transitions: extrema of the derivative, located to a fraction
 * of a sample.
 *
 * A transition is a run of samples with |g| above thr/2 of one sign whose
 * peak exceeds thr (hysteresis keeps noise from splitting an edge). Its
 * position is the peak refined by a parabola through g(i-1), g(i), g(i+1):
 * u = i + 0.5 + (g(i-1) - g(i+1)) / (2 (g(i-1) - 2 g(i) + g(i+1))), Q16,
 * clamped to half a sample. This is the coarse location used to build the
 * bit grid; refine.c re-locates every transition from the decoded pattern.
 */
#include "det_internal.h"

/* The parabola's offset from the peak's centre, Q16 samples, within half a
 * sample. |g| <= 2 DET_MAX_WIDTH 65535 < 2^19, so den lies within 2^22 and
 * (gm - gp) 2^16 fits int32 when |gm - gp| < 2^15: one 32-bit division then. */
static int32_t subsample_q16(int32_t gm, int32_t g0, int32_t gp)
{
    const int32_t den = 2 * (gm - 2 * g0 + gp);
    if (den == 0)
        return 0;
    const int32_t dg = gm - gp;
    if (dg >= -Q16_HALF && dg < Q16_HALF) { /* the usual case, clamped in 32 bits */
        const int32_t q = dg * Q16 / den;
        return q > Q16_HALF ? Q16_HALF : q < -Q16_HALF ? -Q16_HALF : q;
    }
    int64_t d = ((int64_t)dg * Q16) / den;
    if (d > Q16_HALF)
        d = Q16_HALF;
    if (d < -Q16_HALF)
        d = -Q16_HALF;
    return (int32_t)d;
}

static void emit(det_ctx_t *c, uint32_t i, int32_t peak)
{
    const uint32_t ne = c->ne, w = c->dw;
    if (ne >= c->max_edges)
        return;
    /* a peak within two samples of the derivative's reach of either end is
     * cut off there and lies off its edge */
    if (i < 2u * w + 2u || i + 2u * w + 3u > c->n)
        return;
    const int32_t gm = det_deriv_w(c->p, i - 1u, w), gp = det_deriv_w(c->p, i + 1u, w);
    c->epos[ne] = (int32_t)(i * (uint32_t)Q16) + Q16_HALF + subsample_q16(gm, peak, gp);
    c->eamp[ne] = (int8_t)(peak >> c->ashift);
    c->egi[ne] = 0;
    c->eflag[ne] = 0;
    c->ne = ne + 1u;
}

/* g at the sample q points to, half-width w (det_deriv_w()) */
static PLIM_ALWAYS_INLINE int32_t deriv_at(const uint16_t *q, uint32_t w)
{
    int32_t g = (int32_t)q[1] - (int32_t)q[-1];
    for (uint32_t k = 2; k <= w; k++)
        g += (int32_t)q[k] - (int32_t)q[-(int32_t)k];
    return g;
}

/* The quiet stretch of scan() at half-width 1 from q (< end): the first
 * q' whose g leaves the quiet band, (uint32_t)(g + half) > quiet, or the
 * first of the last three samples before end (q' < end always; scan()
 * tests those one by one). Each sample is loaded once: g(q) = p[q+1] -
 * p[q-1], and the three samples in hand rotate through a, b, c. */
static const uint16_t *quiet_run1(const uint16_t *q, const uint16_t *end, int32_t half,
                                  uint32_t quiet)
{
    int32_t a = q[-1], b = q[0];
    for (; end - q > 3; q += 3) {
        const int32_t c = q[1]; /* a, b, c: p[q-1], p[q], p[q+1] */
        if ((uint32_t)(c - a + half) > quiet)
            return q;
        a = q[2]; /* b, c, a */
        if ((uint32_t)(a - b + half) > quiet)
            return q + 1;
        b = q[3]; /* c, a, b */
        if ((uint32_t)(b - c + half) > quiet)
            return q + 2;
    }
    return q;
}

/* The scan of det_find_edges() at half-width w (samples), over a pointer q
 * to the sample. Between transitions, |g| <= thr/2: g + thr/2 <= thr/2 * 2,
 * unsigned. A run of one sign sgn lasts while g sgn > thr/2; its peak is
 * the first largest g sgn, a transition when that exceeds thr. A run that
 * ends on the other sign beyond thr/2 starts the next one there. */
static PLIM_ALWAYS_INLINE void scan(det_ctx_t *c, uint32_t w)
{
    const int32_t thr = c->thr, half = thr / 2;
    const uint32_t quiet = 2u * (uint32_t)half;
    const uint16_t *p = c->p;
    /* peaks need a neighbour on each side for the parabola */
    const uint16_t *q = p + w + 1u, *const end = p + (c->n - w - 1u);
    for (; q < end; q++) {
        if (w == 1u) /* the usual width: most of the quiet stretch at once */
            q = quiet_run1(q, end, half, quiet);
        int32_t g = deriv_at(q, w);
        if ((uint32_t)(g + half) <= quiet)
            continue; /* the common case: between transitions */
        do {
            const int32_t sgn = g > 0 ? 1 : -1;
            int32_t best = g * sgn; /* |peak| */
            const uint16_t *at = q;
            for (;;) {
                if (++q == end) {
                    if (best > thr) /* beyond max_edges: not a tape (emit drops it) */
                        emit(c, (uint32_t)(at - p), best * sgn);
                    return;
                }
                g = deriv_at(q, w);
                const int32_t t = g * sgn;
                if (t <= half)
                    break;
                if (t > best) {
                    best = t;
                    at = q;
                }
            }
            if (best > thr)
                emit(c, (uint32_t)(at - p), best * sgn);
        } while ((uint32_t)(g + half) > quiet); /* the other sign: the next run */
    }
}

int det_find_edges(det_ctx_t *c)
{
    c->ne = 0;
    DET_FOR_WIDTH(c->dw, scan, c);
    return PLIM_OK;
}
